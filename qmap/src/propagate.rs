//! Propagation over a discrete factor graph of pairwise and ternary potentials.
//!
//! The core is generic over the number of states `n` of every variable (the triplet
//! map uses `n = 20`, the seed's own test graphs use `n = 2`). A [`Model`] holds
//! variables with optional priors and factors; each factor refers to a shared
//! [`Potential`] (the composition table, a permutation table, or any user tensor).
//!
//! The joint is `P(x) ∝ Π_v prior_v(x_v) · Π_f ψ_f(x_f)`. Methods:
//!
//! - [`exact`]: variable elimination over dense tensors with a min-fill order, run as a
//!   two-pass sum-product on the bucket (clique) tree, so all marginals cost about three
//!   eliminations. Clusters are walked depth-first with pruning of zero products and never
//!   stored; only messages over separators are. Refuses, before allocating anything, when
//!   a message would exceed [`ExactParams::max_factor_entries`] or a cluster
//!   [`ExactParams::max_cluster_entries`].
//! - [`brute_force`]: enumeration of every joint assignment (for tests; tiny models only).
//! - [`greedy`]: the seed's ISC-ordered single pass. Observed variables are sources; a
//!   factor with one or two finished variables proposes, for each unfinished variable, the
//!   message obtained from the finished variables' marginals (unfinished ones uniform);
//!   the candidate with the highest ISC is committed and never revisited. Incremental: a
//!   priority queue with lazy invalidation, only the factors touching the committed
//!   variable are re-evaluated.
//! - [`decay`]: the seed's *composition level*: the same pass on scalars, with
//!   `CL = (1−α)·CL_parent` for one finished neighbour and `(1−α²)·mean` for two.
//! - [`loopy_bp`]: damped synchronous loopy belief propagation (sum-product) over the
//!   same factors: the better approximate method (it also revises observed variables and
//!   uses every factor, not a single best path).

use std::collections::BinaryHeap;
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::error::QmapError;

/// Information score of a distribution over `n` states: `1 − H/ln n` (natural log).
///
/// `0` for the uniform distribution, `1` for a certain one. `O(n)`.
pub fn isc_of(p: &[f64]) -> f64 {
    let n = p.len();
    if n <= 1 {
        return 1.0;
    }
    let h: f64 = p.iter().filter(|&&x| x > 0.0).map(|&x| -x * x.ln()).sum();
    (1.0 - h / (n as f64).ln()).clamp(0.0, 1.0)
}

/// Normalise in place; returns the sum before normalisation (0 leaves `p` untouched).
fn normalize(p: &mut [f64]) -> f64 {
    let s: f64 = p.iter().sum();
    if s > 0.0 && s.is_finite() {
        let inv = 1.0 / s;
        p.iter_mut().for_each(|x| *x *= inv);
    }
    s
}

/// A non-negative potential over 2 or 3 variables with `n` states each.
///
/// Stored densely (row-major, the last variable fastest), plus the sums over each single
/// axis (used when one input is uniform).
#[derive(Debug, Clone)]
pub struct Potential {
    n: usize,
    arity: usize,
    dense: Vec<f64>,
    nnz: usize,
    /// Per row of the last axis (ternary: per `(i, j)`; pairwise: per `i`), the
    /// half-open range `[lo, hi)` holding all its non-zeros (empty rows: `lo = hi`).
    span: Vec<(u16, u16)>,
    /// `axis_sum[p]`: the potential summed over axis `p`, row-major over the other axes
    /// (for arity 2 it is a vector of length `n`).
    axis_sum: Vec<Vec<f64>>,
}

impl Potential {
    /// Build a potential of `arity` (2 or 3) over `n` states from its dense values
    /// (length `n^arity`, row-major, last index fastest). Values must be finite and
    /// non-negative. `O(n^arity)`.
    pub fn new(n: usize, arity: usize, dense: Vec<f64>) -> Result<Self, QmapError> {
        if !(2..=3).contains(&arity) {
            return Err(QmapError::InvalidModel(format!(
                "potential arity must be 2 or 3, got {arity}"
            )));
        }
        if n == 0 || n > u16::MAX as usize {
            return Err(QmapError::InvalidModel(format!(
                "number of states must be in 1..=65535, got {n}"
            )));
        }
        let len = n.pow(arity as u32);
        if dense.len() != len {
            return Err(QmapError::InvalidModel(format!(
                "potential over {arity} variables with {n} states needs {len} values, got {}",
                dense.len()
            )));
        }
        if let Some(i) = dense.iter().position(|v| !v.is_finite() || *v < 0.0) {
            return Err(QmapError::InvalidModel(format!(
                "potential value {i} is {} (must be finite and non-negative)",
                dense[i]
            )));
        }
        let nnz = dense.iter().filter(|&&v| v != 0.0).count();
        let span: Vec<(u16, u16)> = dense
            .chunks(n)
            .map(|row| {
                let lo = row.iter().position(|&v| v != 0.0).unwrap_or(0);
                let hi = row.iter().rposition(|&v| v != 0.0).map_or(lo, |h| h + 1);
                (lo as u16, hi as u16)
            })
            .collect();
        let mut axis_sum = Vec::with_capacity(arity);
        for p in 0..arity {
            let mut s = vec![0.0; n.pow(arity as u32 - 1)];
            for (flat, &v) in dense.iter().enumerate() {
                if v == 0.0 {
                    continue;
                }
                let idx = if arity == 3 {
                    [flat / (n * n), (flat / n) % n, flat % n]
                } else {
                    [flat / n, flat % n, 0]
                };
                let mut o = 0usize;
                for (q, &x) in idx.iter().enumerate().take(arity) {
                    if q != p {
                        o = o * n + x;
                    }
                }
                s[o] += v;
            }
            axis_sum.push(s);
        }
        Ok(Potential {
            n,
            arity,
            dense,
            nnz,
            span,
            axis_sum,
        })
    }

    /// Number of states of each variable.
    pub fn num_states(&self) -> usize {
        self.n
    }

    /// Number of variables (2 or 3).
    pub fn arity(&self) -> usize {
        self.arity
    }

    /// Dense values, row-major, last variable fastest.
    pub fn dense(&self) -> &[f64] {
        &self.dense
    }

    /// Number of non-zero entries.
    pub fn nnz(&self) -> usize {
        self.nnz
    }

    /// Unnormalised message to position `target`: `out[x_t] = Σ ψ(x)·Π_{p≠t} in_p(x_p)`,
    /// where `None` inputs are uniform (a constant factor, dropped). `out` has length `n`
    /// and is overwritten. The input at `target` is ignored.
    ///
    /// Cost: `O(n^arity)` dense multiply-adds (vectorised, zero inputs skipped) when every
    /// other input is given, `O(n²)` when one of the two others is uniform (ternary),
    /// `O(n)` when all others are uniform.
    ///
    /// Errors (nothing written) when `inputs` does not have one entry per variable,
    /// `target` is out of range, or `out` or a given input does not have length `n`.
    pub fn message(
        &self,
        inputs: &[Option<&[f64]>],
        target: usize,
        out: &mut [f64],
    ) -> Result<(), QmapError> {
        let n = self.n;
        if inputs.len() != self.arity
            || target >= self.arity
            || out.len() != n
            || inputs.iter().flatten().any(|x| x.len() != n)
        {
            return Err(QmapError::InvalidModel(format!(
                "message of a potential over {} variables with {n} states: wrong input, \
                 target or output size",
                self.arity
            )));
        }
        self.message_unchecked(inputs, target, out);
        Ok(())
    }

    fn message_unchecked(&self, inputs: &[Option<&[f64]>], target: usize, out: &mut [f64]) {
        let n = self.n;
        out.iter_mut().for_each(|x| *x = 0.0);
        let mut oth = [0usize; 2];
        let mut no = 0;
        for p in 0..self.arity {
            if p != target {
                oth[no] = p;
                no += 1;
            }
        }
        let others = &oth[..no];
        let ng = others.iter().filter(|&&p| inputs[p].is_some()).count();
        if ng == 0 {
            // sum over all other axes
            if self.arity == 2 {
                out.copy_from_slice(&self.axis_sum[others[0]]);
            } else {
                // axis_sum over others[0] gives a matrix over (others[1], target) in order
                let s = &self.axis_sum[others[0]];
                let (a, b) = (others[1], target); // remaining axes, in increasing order
                for x in 0..n {
                    for y in 0..n {
                        let v = s[x * n + y];
                        if a < b {
                            out[y] += v;
                        } else {
                            out[x] += v;
                        }
                    }
                }
            }
            return;
        }
        if self.arity == 3 && ng == 1 {
            let (g, u) = if inputs[others[0]].is_some() {
                (others[0], others[1])
            } else {
                (others[1], others[0])
            };
            let input = inputs[g].unwrap_or(&[]);
            // matrix over (g, target) in increasing axis order
            mat_vec(out, &self.axis_sum[u], n, input, g < target);
            return;
        }
        let d = &self.dense;
        if self.arity == 2 {
            let input = inputs[others[0]].unwrap_or(&[]);
            mat_vec(out, d, n, input, target == 1);
            return;
        }
        let none: &[f64] = &[];
        let (a, b, c) = (
            inputs[0].unwrap_or(none),
            inputs[1].unwrap_or(none),
            inputs[2].unwrap_or(none),
        );
        let sp = &self.span;
        match target {
            2 => {
                for (i, &ai) in a.iter().enumerate().take(n) {
                    if ai == 0.0 {
                        continue;
                    }
                    for (j, &bj) in b.iter().enumerate().take(n) {
                        let w = ai * bj;
                        let r = i * n + j;
                        let (lo, hi) = (sp[r].0 as usize, sp[r].1 as usize);
                        if w != 0.0 && lo < hi {
                            axpy(&mut out[lo..hi], w, &d[r * n + lo..r * n + hi]);
                        }
                    }
                }
            }
            0 | 1 if n == crate::edc::NUM_STATES => {
                let w = if target == 0 { b } else { a };
                rows_dot_fixed::<{ crate::edc::NUM_STATES }>(d, w, c, target == 0, out);
            }
            0 | 1 => {
                // out[x] = c · (Σ_y w_y T_row(x, y)): accumulate the rows, one dot at the end
                let mut acc_buf = [0.0f64; 64];
                let mut acc_heap = Vec::new();
                let acc: &mut [f64] = if n <= 64 {
                    &mut acc_buf[..n]
                } else {
                    acc_heap.resize(n, 0.0);
                    &mut acc_heap
                };
                let (w, stride_x, stride_y) = if target == 0 { (b, n, 1) } else { (a, 1, n) };
                for (x, o) in out.iter_mut().enumerate().take(n) {
                    acc.iter_mut().for_each(|v| *v = 0.0);
                    for (y, &wy) in w.iter().enumerate().take(n) {
                        let r = x * stride_x + y * stride_y;
                        let (lo, hi) = (sp[r].0 as usize, sp[r].1 as usize);
                        if wy != 0.0 && lo < hi {
                            axpy(&mut acc[lo..hi], wy, &d[r * n + lo..r * n + hi]);
                        }
                    }
                    *o = dot(acc, c);
                }
            }
            _ => {}
        }
    }

    /// All three (or two) messages at once from full inputs:
    /// `outs[t][x_t] = Σ ψ(x)·Π_{p≠t} in_p(x_p)`. `O(n^arity)` dense multiply-adds.
    ///
    /// Errors (nothing written) when the number or length of inputs or outputs is wrong.
    pub fn messages_all(&self, inputs: &[&[f64]], outs: &mut [Vec<f64>]) -> Result<(), QmapError> {
        let n = self.n;
        if inputs.len() != self.arity
            || outs.len() != self.arity
            || inputs.iter().any(|x| x.len() != n)
            || outs.iter().any(|x| x.len() != n)
        {
            return Err(QmapError::InvalidModel(format!(
                "messages of a potential over {} variables with {n} states: wrong input or \
                 output sizes",
                self.arity
            )));
        }
        for o in outs.iter_mut() {
            o.iter_mut().for_each(|x| *x = 0.0);
        }
        let d = &self.dense;
        if self.arity == 2 {
            let (a, b) = (inputs[0], inputs[1]);
            let (o0, o1) = outs.split_at_mut(1);
            for i in 0..n {
                let row = &d[i * n..(i + 1) * n];
                o0[0][i] = dot(row, b);
                if a[i] != 0.0 {
                    axpy(&mut o1[0], a[i], row);
                }
            }
        } else {
            let (a, b, c) = (inputs[0], inputs[1], inputs[2]);
            let (o0, rest) = outs.split_at_mut(1);
            let (o1, o2) = rest.split_at_mut(1);
            let (o0, o1, o2) = (&mut o0[0], &mut o1[0], &mut o2[0]);
            for i in 0..n {
                for j in 0..n {
                    let r = (i * n + j) * n;
                    let row = &d[r..r + n];
                    let dc = dot(row, c);
                    o0[i] += b[j] * dc;
                    o1[j] += a[i] * dc;
                    let w = a[i] * b[j];
                    if w != 0.0 {
                        axpy(o2, w, row);
                    }
                }
            }
        }
        Ok(())
    }
}

/// Fixed-size kernel of [`Potential::message`] for targets 0 and 1 of a ternary
/// potential with `M` states: `out[x] = Σ_k c_k Σ_y w_y T[row(x, y)][k]`, with
/// `row(x, y) = x·M + y` (`target0`) or `y·M + x`. Fully unrolled over `M`.
fn rows_dot_fixed<const M: usize>(d: &[f64], w: &[f64], c: &[f64], target0: bool, out: &mut [f64]) {
    let (Ok(c), Ok(w), Ok(out)) = (
        <&[f64; M]>::try_from(c),
        <&[f64; M]>::try_from(w),
        <&mut [f64; M]>::try_from(out),
    ) else {
        return;
    };
    if d.len() < M * M * M {
        return;
    }
    #[allow(clippy::needless_range_loop)]
    for x in 0..M {
        let mut acc = [0.0; M];
        for y in 0..M {
            let wy = w[y];
            if wy == 0.0 {
                continue;
            }
            let r = if target0 { x * M + y } else { y * M + x };
            let Ok(row) = <&[f64; M]>::try_from(&d[r * M..r * M + M]) else {
                return;
            };
            for k in 0..M {
                acc[k] += wy * row[k];
            }
        }
        let mut s = 0.0;
        for k in 0..M {
            s += acc[k] * c[k];
        }
        out[x] = s;
    }
}

/// `out += w · x` (vectorisable).
#[inline]
fn axpy(out: &mut [f64], w: f64, x: &[f64]) {
    for (o, &v) in out.iter_mut().zip(x) {
        *o += w * v;
    }
}

/// `out` from the row-major n×n matrix `m` and `input`: with `input_on_rows`,
/// `out += Σ_x input_x · m[x, ·]` (skipping zero weights); otherwise `out[y] = m[y, ·] ·
/// input`. O(n²).
#[inline]
fn mat_vec(out: &mut [f64], m: &[f64], n: usize, input: &[f64], input_on_rows: bool) {
    if input_on_rows {
        for (x, &w) in input.iter().enumerate().take(n) {
            if w != 0.0 {
                axpy(out, w, &m[x * n..(x + 1) * n]);
            }
        }
    } else {
        for (y, o) in out.iter_mut().enumerate().take(n) {
            *o = dot(&m[y * n..(y + 1) * n], input);
        }
    }
}

/// Dot product with four independent accumulators (vectorisable).
#[inline]
fn dot(x: &[f64], y: &[f64]) -> f64 {
    let len = x.len().min(y.len());
    let (x, y) = (&x[..len], &y[..len]);
    let mut acc = [0.0; 4];
    let xc = x.chunks_exact(4);
    let yc = y.chunks_exact(4);
    let (xr, yr) = (xc.remainder(), yc.remainder());
    for (a, b) in xc.zip(yc) {
        for l in 0..4 {
            acc[l] += a[l] * b[l];
        }
    }
    let mut s = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for (a, b) in xr.iter().zip(yr) {
        s += a * b;
    }
    s
}

/// One factor: the variables it joins (in the potential's axis order) and its potential.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Factor {
    /// Variable indices, `vars[..arity]` used.
    pub vars: [u32; 3],
    /// Number of variables (2 or 3).
    pub arity: u8,
    /// Index into [`Model::potentials`].
    pub potential: u32,
}

impl Factor {
    /// The variables of this factor.
    pub fn vars(&self) -> &[u32] {
        &self.vars[..self.arity as usize]
    }
}

/// A discrete factor graph: `num_vars` variables of `n` states each, optional priors,
/// shared potentials, and factors.
#[derive(Debug, Clone)]
pub struct Model {
    n: usize,
    priors: Vec<Option<Vec<f64>>>,
    potentials: Vec<Arc<Potential>>,
    factors: Vec<Factor>,
}

impl Model {
    /// An empty model whose variables have `n` states.
    pub fn new(n: usize) -> Self {
        Model {
            n,
            priors: Vec::new(),
            potentials: Vec::new(),
            factors: Vec::new(),
        }
    }

    /// Number of states of every variable.
    pub fn num_states(&self) -> usize {
        self.n
    }

    /// Number of variables.
    pub fn num_vars(&self) -> usize {
        self.priors.len()
    }

    /// Add a variable with an optional prior (finite, non-negative, positive sum; it is
    /// stored normalised). Returns its index. `O(n)`.
    pub fn add_var(&mut self, prior: Option<&[f64]>) -> Result<usize, QmapError> {
        let id = self.priors.len();
        let p = match prior {
            None => None,
            Some(p) => Some(self.check_prior(id, p)?),
        };
        self.priors.push(p);
        Ok(id)
    }

    fn check_prior(&self, id: usize, p: &[f64]) -> Result<Vec<f64>, QmapError> {
        if p.len() != self.n {
            return Err(QmapError::InvalidModel(format!(
                "prior of variable {id} has {} values, expected {}",
                p.len(),
                self.n
            )));
        }
        if let Some(i) = p.iter().position(|v| !v.is_finite() || *v < 0.0) {
            return Err(QmapError::InvalidModel(format!(
                "prior of variable {id}: value {i} is {} (must be finite and non-negative)",
                p[i]
            )));
        }
        let mut q = p.to_vec();
        if normalize(&mut q) <= 0.0 {
            return Err(QmapError::InvalidModel(format!(
                "prior of variable {id} sums to zero"
            )));
        }
        Ok(q)
    }

    /// Replace the prior of variable `v` (`None` = unobserved). `O(n)`.
    pub fn set_prior(&mut self, v: usize, prior: Option<&[f64]>) -> Result<(), QmapError> {
        if v >= self.priors.len() {
            return Err(QmapError::InvalidModel(format!(
                "variable {v} does not exist (model has {})",
                self.priors.len()
            )));
        }
        self.priors[v] = match prior {
            None => None,
            Some(p) => Some(self.check_prior(v, p)?),
        };
        Ok(())
    }

    /// The (normalised) prior of variable `v`, if any.
    pub fn prior(&self, v: usize) -> Option<&[f64]> {
        self.priors.get(v).and_then(|p| p.as_deref())
    }

    /// Register a shared potential; returns its index. Its state count must match.
    pub fn add_potential(&mut self, p: Arc<Potential>) -> Result<u32, QmapError> {
        if p.num_states() != self.n {
            return Err(QmapError::InvalidModel(format!(
                "potential has {} states, model has {}",
                p.num_states(),
                self.n
            )));
        }
        self.potentials.push(p);
        Ok((self.potentials.len() - 1) as u32)
    }

    /// The registered potentials.
    pub fn potentials(&self) -> &[Arc<Potential>] {
        &self.potentials
    }

    /// Add a factor joining `vars` (distinct, existing; as many as the potential's arity)
    /// through potential `potential`. Returns its index. `O(1)`.
    pub fn add_factor(&mut self, vars: &[usize], potential: u32) -> Result<usize, QmapError> {
        let pot = self.potentials.get(potential as usize).ok_or_else(|| {
            QmapError::InvalidModel(format!("potential {potential} does not exist"))
        })?;
        if vars.len() != pot.arity() {
            return Err(QmapError::InvalidModel(format!(
                "factor over {} variables uses a potential of arity {}",
                vars.len(),
                pot.arity()
            )));
        }
        let mut fv = [0u32; 3];
        for (q, &v) in vars.iter().enumerate() {
            if v >= self.priors.len() {
                return Err(QmapError::InvalidModel(format!(
                    "factor refers to variable {v}, model has {}",
                    self.priors.len()
                )));
            }
            if vars[..q].contains(&v) {
                return Err(QmapError::InvalidModel(format!(
                    "factor joins variable {v} twice"
                )));
            }
            fv[q] = v as u32;
        }
        self.factors.push(Factor {
            vars: fv,
            arity: vars.len() as u8,
            potential,
        });
        Ok(self.factors.len() - 1)
    }

    /// The factors.
    pub fn factors(&self) -> &[Factor] {
        &self.factors
    }

    /// For each variable, the factors touching it (CSR: offsets and factor ids).
    /// `O(V + F)`.
    pub fn adjacency(&self) -> (Vec<usize>, Vec<u32>) {
        let nv = self.num_vars();
        let mut deg = vec![0usize; nv + 1];
        for f in &self.factors {
            for &v in f.vars() {
                deg[v as usize + 1] += 1;
            }
        }
        for i in 0..nv {
            deg[i + 1] += deg[i];
        }
        let mut fill = deg.clone();
        let mut ids = vec![0u32; deg[nv]];
        for (fi, f) in self.factors.iter().enumerate() {
            for &v in f.vars() {
                ids[fill[v as usize]] = fi as u32;
                fill[v as usize] += 1;
            }
        }
        (deg, ids)
    }

    fn uniform(&self) -> Vec<f64> {
        vec![1.0 / self.n as f64; self.n]
    }
}

/// Output of a propagation method: one normalised distribution per variable.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Marginals {
    /// `marginals[v]` has `n` entries summing to 1.
    pub marginals: Vec<Vec<f64>>,
    /// Method-specific order: greedy commit order of unobserved variables, or the exact
    /// elimination order; empty for loopy BP and brute force.
    pub order: Vec<usize>,
    /// Whether each variable received information (observed, or reached by propagation).
    pub reached: Vec<bool>,
    /// Iterations run (loopy BP); 0 otherwise.
    pub iterations: usize,
    /// Whether the method converged (always true except for loopy BP).
    pub converged: bool,
}

// ------------------------------------------------------------------------------------
// greedy
// ------------------------------------------------------------------------------------

/// Heap key of a candidate: score bits (non-negative f64 bits order like the values),
/// then the lowest variable, then the lowest slot `factor·3 + position` first.
#[inline]
fn cand_key(score: f64, var: u32, slot: u32) -> u128 {
    let sc = if score > 0.0 { score } else { 0.0 };
    ((sc.to_bits() as u128) << 64) | (((!var) as u128) << 32) | ((!slot) as u128)
}

#[inline]
fn cand_unpack(key: u128) -> (u64, usize, usize) {
    (
        (key >> 64) as u64,
        !((key >> 32) as u32) as usize,
        !(key as u32) as usize,
    )
}

/// A slot score that never matches a real one (scores are finite, ≥ 0).
const NO_SCORE: u64 = u64::MAX;

fn check_slots(model: &Model) -> Result<(), QmapError> {
    if model.factors.len() >= (u32::MAX / 3) as usize || model.num_vars() >= u32::MAX as usize {
        return Err(QmapError::InvalidModel(format!(
            "too many factors ({}) or variables ({}) for the candidate queue",
            model.factors.len(),
            model.num_vars()
        )));
    }
    Ok(())
}

/// The seed's greedy single pass (see the module docs).
///
/// Observed variables keep their priors; every other variable reached gets the committed
/// candidate; unreachable ones stay uniform. Ties in ISC go to the lowest variable index,
/// then the lowest factor index.
///
/// Complexity: each factor is re-evaluated at most once per finished variable it holds,
/// so `O(F·c + F log F)` with `c` the cost of one message (`O(nnz)` with two known
/// inputs, `O(n²)` with one).
pub fn greedy(model: &Model) -> Result<Marginals, QmapError> {
    let n = model.n;
    let nv = model.num_vars();
    let (off, adj) = model.adjacency();
    let mut marg: Vec<Vec<f64>> = (0..nv)
        .map(|v| model.priors[v].clone().unwrap_or_else(|| model.uniform()))
        .collect();
    let mut done: Vec<bool> = model.priors.iter().map(|p| p.is_some()).collect();
    check_slots(model)?;
    let mut slot_score = vec![NO_SCORE; model.factors.len() * 3];
    let mut heap: BinaryHeap<u128> = BinaryHeap::new();
    let mut buf = vec![0.0; n];

    // evaluate the candidate of (factor, pos) into buf; returns ISC or None
    let eval = |f: usize, pos: usize, marg: &[Vec<f64>], done: &[bool], buf: &mut [f64]| {
        let fac = &model.factors[f];
        let pot = &model.potentials[fac.potential as usize];
        let mut inputs: [Option<&[f64]>; 3] = [None, None, None];
        for (q, &v) in fac.vars().iter().enumerate() {
            if q != pos && done[v as usize] {
                inputs[q] = Some(&marg[v as usize]);
            }
        }
        pot.message_unchecked(&inputs[..fac.arity as usize], pos, buf);
        if normalize(buf) > 0.0 {
            Some(isc_of(buf))
        } else {
            None
        }
    };

    let push_factor = |f: usize,
                       marg: &[Vec<f64>],
                       done: &[bool],
                       slot_score: &mut [u64],
                       heap: &mut BinaryHeap<u128>,
                       buf: &mut [f64]| {
        let fac = &model.factors[f];
        let vars = fac.vars();
        if !vars.iter().any(|&v| done[v as usize]) {
            return;
        }
        for (pos, &v) in vars.iter().enumerate() {
            if done[v as usize] {
                continue;
            }
            let slot = f * 3 + pos;
            match eval(f, pos, marg, done, buf) {
                Some(score) => {
                    let key = cand_key(score, v, slot as u32);
                    slot_score[slot] = cand_unpack(key).0;
                    heap.push(key);
                }
                None => slot_score[slot] = NO_SCORE,
            }
        }
    };

    for f in 0..model.factors.len() {
        push_factor(f, &marg, &done, &mut slot_score, &mut heap, &mut buf);
    }
    let mut order = Vec::new();
    while let Some(key) = heap.pop() {
        let (bits, v, slot) = cand_unpack(key);
        if done[v] || slot_score[slot] != bits {
            continue;
        }
        if eval(slot / 3, slot % 3, &marg, &done, &mut buf).is_none() {
            continue;
        }
        marg[v].copy_from_slice(&buf);
        done[v] = true;
        order.push(v);
        for &g in &adj[off[v]..off[v + 1]] {
            push_factor(
                g as usize,
                &marg,
                &done,
                &mut slot_score,
                &mut heap,
                &mut buf,
            );
        }
    }
    Ok(Marginals {
        marginals: marg,
        order,
        reached: done,
        iterations: 0,
        converged: true,
    })
}

/// Output of the decay model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DecayLevels {
    /// Composition level per variable (0 where unreachable).
    pub level: Vec<f64>,
    /// Commit order of the unobserved variables reached.
    pub order: Vec<usize>,
}

/// The seed's composition level ("decay model"): observed variables start at
/// `initial[v]` (normally their ISC); the greedy pass runs on scalars with
/// `CL = (1−α)·CL_known` when one other variable of the factor is finished and
/// `(1−α²)·(CL_1 + CL_2)/2` when both are (pairwise factors: `(1−α)·CL_other`).
/// The seed uses `α = 0.5`. Ties go to the lowest variable index.
///
/// `initial` must have one entry per variable (`None` = unobserved), each finite and
/// non-negative. Complexity `O(F log F)`.
pub fn decay(model: &Model, initial: &[Option<f64>], alpha: f64) -> Result<DecayLevels, QmapError> {
    let nv = model.num_vars();
    if initial.len() != nv {
        return Err(QmapError::InvalidModel(format!(
            "decay model needs {nv} initial levels, got {}",
            initial.len()
        )));
    }
    if !(0.0..=1.0).contains(&alpha) {
        return Err(QmapError::InvalidModel(format!(
            "decay factor alpha must be in [0, 1], got {alpha}"
        )));
    }
    if let Some(v) = initial
        .iter()
        .position(|x| x.is_some_and(|x| !x.is_finite() || x < 0.0))
    {
        return Err(QmapError::InvalidModel(format!(
            "initial level of variable {v} must be finite and non-negative"
        )));
    }
    let (off, adj) = model.adjacency();
    let mut level: Vec<f64> = initial.iter().map(|x| x.unwrap_or(0.0)).collect();
    let mut done: Vec<bool> = initial.iter().map(|x| x.is_some()).collect();
    check_slots(model)?;
    let mut slot_score = vec![NO_SCORE; model.factors.len() * 3];
    let mut heap: BinaryHeap<u128> = BinaryHeap::new();
    let eval = |f: usize, pos: usize, level: &[f64], done: &[bool]| -> Option<f64> {
        let fac = &model.factors[f];
        let mut known = [0.0; 2];
        let mut nk = 0;
        for (q, &v) in fac.vars().iter().enumerate() {
            if q != pos && done[v as usize] {
                known[nk] = level[v as usize];
                nk += 1;
            }
        }
        match nk {
            1 => Some((1.0 - alpha) * known[0]),
            2 => Some((1.0 - alpha * alpha) * 0.5 * (known[0] + known[1])),
            _ => None,
        }
    };
    let push_factor = |f: usize,
                       level: &[f64],
                       done: &[bool],
                       slot_score: &mut [u64],
                       heap: &mut BinaryHeap<u128>| {
        let fac = &model.factors[f];
        for (pos, &v) in fac.vars().iter().enumerate() {
            if done[v as usize] {
                continue;
            }
            let slot = f * 3 + pos;
            match eval(f, pos, level, done) {
                Some(score) => {
                    let key = cand_key(score, v, slot as u32);
                    slot_score[slot] = cand_unpack(key).0;
                    heap.push(key);
                }
                None => slot_score[slot] = NO_SCORE,
            }
        }
    };
    for f in 0..model.factors.len() {
        push_factor(f, &level, &done, &mut slot_score, &mut heap);
    }
    let mut order = Vec::new();
    while let Some(key) = heap.pop() {
        let (bits, v, slot) = cand_unpack(key);
        if done[v] || slot_score[slot] != bits {
            continue;
        }
        level[v] = f64::from_bits(bits);
        done[v] = true;
        order.push(v);
        for &g in &adj[off[v]..off[v + 1]] {
            push_factor(g as usize, &level, &done, &mut slot_score, &mut heap);
        }
    }
    Ok(DecayLevels { level, order })
}

// ------------------------------------------------------------------------------------
// exact: variable elimination on the bucket tree
// ------------------------------------------------------------------------------------

/// Parameters of [`exact`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExactParams {
    /// Largest dense intermediate factor that may be stored (a message over a separator),
    /// in entries. Bounds memory: default `2^25` (≈ 33 M entries, 256 MB of f64).
    pub max_factor_entries: u64,
    /// Largest cluster (`n^|cluster|` joint assignments) whose product may be enumerated.
    /// Clusters are never stored, only walked depth-first with zero pruning, so this
    /// bounds time, not memory. Default `20^7` ≈ 1.3·10⁹.
    pub max_cluster_entries: u64,
}

impl Default for ExactParams {
    fn default() -> Self {
        ExactParams {
            max_factor_entries: 1 << 25,
            max_cluster_entries: 1_280_000_000,
        }
    }
}

impl ExactParams {
    /// Check every field: both limits at least 1. O(1).
    ///
    /// # Errors
    /// [`QmapError::InvalidParam`] naming the field.
    pub fn validate(&self) -> Result<(), QmapError> {
        if self.max_factor_entries == 0 {
            return Err(QmapError::param("max_factor_entries", "must be at least 1"));
        }
        if self.max_cluster_entries == 0 {
            return Err(QmapError::param(
                "max_cluster_entries",
                "must be at least 1",
            ));
        }
        Ok(())
    }
}

#[derive(Debug, Clone)]
struct Tensor {
    vars: Vec<usize>,
    data: Vec<f64>,
}

/// Product of `inputs` over the assignments of `scope`, summed onto `out_vars ⊆ scope`.
/// Depth-first over the scope with pruning of zero partial products.
/// Cost `O(n^|scope| · |inputs|)` at worst, much less when the inputs are sparse.
fn contract(n: usize, scope: &[usize], inputs: &[&Tensor], out_vars: &[usize]) -> Tensor {
    // order scope: variables in more inputs first (earlier pruning)
    let mut order: Vec<usize> = scope.to_vec();
    order.sort_by_key(|v| {
        (
            std::cmp::Reverse(inputs.iter().filter(|t| t.vars.contains(v)).count()),
            *v,
        )
    });
    let d = order.len();
    let stride_of = |vars: &[usize], v: usize| -> usize {
        match vars.iter().position(|&u| u == v) {
            None => 0,
            Some(p) => n.pow((vars.len() - 1 - p) as u32),
        }
    };
    let in_strides: Vec<Vec<usize>> = inputs
        .iter()
        .map(|t| order.iter().map(|&v| stride_of(&t.vars, v)).collect())
        .collect();
    let out_strides: Vec<usize> = order.iter().map(|&v| stride_of(out_vars, v)).collect();
    // inputs ready (all vars assigned) at each depth; scalars at "depth -1"
    let mut ready: Vec<Vec<usize>> = vec![Vec::new(); d];
    let mut base = 1.0;
    for (ti, t) in inputs.iter().enumerate() {
        let r = t
            .vars
            .iter()
            .map(|v| order.iter().position(|u| u == v).unwrap_or(0))
            .max();
        match r {
            Some(r) => ready[r].push(ti),
            None => base *= t.data.first().copied().unwrap_or(1.0),
        }
    }
    let mut out = Tensor {
        vars: out_vars.to_vec(),
        data: vec![0.0; n.pow(out_vars.len() as u32)],
    };
    if d == 0 {
        if let Some(x) = out.data.first_mut() {
            *x = base;
        }
        return out;
    }
    struct Ctx<'a> {
        n: usize,
        inputs: &'a [&'a Tensor],
        in_strides: &'a [Vec<usize>],
        out_strides: &'a [usize],
        ready: &'a [Vec<usize>],
    }
    fn rec(
        c: &Ctx,
        depth: usize,
        partial: f64,
        offs: &mut [usize],
        out_off: usize,
        out: &mut [f64],
    ) {
        let last = depth + 1 == c.ready.len();
        for x in 0..c.n {
            let mut p = partial;
            for &ti in &c.ready[depth] {
                p *= c.inputs[ti].data[offs[ti] + x * c.in_strides[ti][depth]];
                if p == 0.0 {
                    break;
                }
            }
            if p == 0.0 {
                continue;
            }
            let oo = out_off + x * c.out_strides[depth];
            if last {
                out[oo] += p;
            } else {
                let saved: Vec<usize> = offs.to_vec();
                for (ti, o) in offs.iter_mut().enumerate() {
                    *o += x * c.in_strides[ti][depth];
                }
                rec(c, depth + 1, p, offs, oo, out);
                offs.copy_from_slice(&saved);
            }
        }
    }
    let ctx = Ctx {
        n,
        inputs,
        in_strides: &in_strides,
        out_strides: &out_strides,
        ready: &ready,
    };
    let mut offs = vec![0usize; inputs.len()];
    rec(&ctx, 0, base, &mut offs, 0, &mut out.data);
    out
}

fn normalize_tensor(t: &mut Tensor) -> Result<(), QmapError> {
    let s: f64 = t.data.iter().sum();
    if !(s > 0.0 && s.is_finite()) {
        return Err(QmapError::Inconsistent(
            "the priors and factors admit no joint assignment (the joint is zero everywhere)"
                .into(),
        ));
    }
    let inv = 1.0 / s;
    t.data.iter_mut().for_each(|x| *x *= inv);
    Ok(())
}

/// Number of randomised min-fill / min-degree orders tried besides the deterministic
/// min-fill one (graphs of at most [`ORDER_SEARCH_MAX_VARS`] variables).
const ORDER_TRIES: usize = 24;
/// Above this many variables only the deterministic min-fill order is tried.
const ORDER_SEARCH_MAX_VARS: usize = 200;

type Order = (Vec<usize>, Vec<Vec<usize>>, u128);

/// One greedy elimination order: `min_degree` false = min-fill (ties by degree), true =
/// min-degree (ties by fill); remaining ties by a random key when `rng` is given, else by
/// the lowest index. Fails as soon as a message or cluster exceeds the limits.
/// Returns the order, its clusters and the total walk `Σ n^|cluster|`.
/// `O(V² · d²)` with `d` the largest cluster.
fn greedy_order(
    model: &Model,
    params: &ExactParams,
    min_degree: bool,
    mut rng: Option<&mut rand::rngs::ChaCha8Rng>,
) -> Result<Order, QmapError> {
    use rand::RngExt;
    let nv = model.num_vars();
    let mut nb: Vec<std::collections::BTreeSet<usize>> = vec![Default::default(); nv];
    for f in &model.factors {
        for &a in f.vars() {
            for &b in f.vars() {
                if a != b {
                    nb[a as usize].insert(b as usize);
                }
            }
        }
    }
    let mut alive = vec![true; nv];
    let mut order = Vec::with_capacity(nv);
    let mut clusters = Vec::with_capacity(nv);
    let mut total: u128 = 0;
    for _ in 0..nv {
        let mut best: Option<(usize, usize, u64, usize)> = None;
        for v in (0..nv).filter(|&v| alive[v]) {
            let ns: Vec<usize> = nb[v].iter().copied().collect();
            let mut fill = 0;
            for (i, &a) in ns.iter().enumerate() {
                for &b in &ns[i + 1..] {
                    if !nb[a].contains(&b) {
                        fill += 1;
                    }
                }
            }
            let tie = match rng.as_deref_mut() {
                Some(r) => r.random::<u64>(),
                None => v as u64,
            };
            let key = if min_degree {
                (ns.len(), fill, tie, v)
            } else {
                (fill, ns.len(), tie, v)
            };
            if best.is_none_or(|b| key < b) {
                best = Some(key);
            }
        }
        let Some((_, _, _, v)) = best else { break };
        let ns: Vec<usize> = nb[v].iter().copied().collect();
        let stored = (model.n as u128).saturating_pow(ns.len() as u32);
        if stored > params.max_factor_entries as u128 {
            return Err(QmapError::TooLarge {
                needed: stored,
                vars: ns.len(),
                limit: params.max_factor_entries as u128,
            });
        }
        let walked = stored.saturating_mul(model.n as u128);
        if walked > params.max_cluster_entries as u128 {
            return Err(QmapError::TooLarge {
                needed: walked,
                vars: ns.len() + 1,
                limit: params.max_cluster_entries as u128,
            });
        }
        total = total.saturating_add(walked);
        for &a in &ns {
            nb[a].remove(&v);
            for &b in &ns {
                if a != b {
                    nb[a].insert(b);
                }
            }
        }
        alive[v] = false;
        let mut c = vec![v];
        c.extend(ns);
        order.push(v);
        clusters.push(c);
    }
    Ok((order, clusters, total))
}

/// The cheapest of several greedy elimination orders (deterministic min-fill, then, on
/// graphs of at most 200 variables, 24 min-fill / min-degree orders with random tie
/// breaks from a fixed seed), by total walk `Σ n^|cluster|`. Deterministic. Fails with
/// the deterministic min-fill order's error when no order fits the limits.
fn min_fill_order(
    model: &Model,
    params: &ExactParams,
) -> Result<(Vec<usize>, Vec<Vec<usize>>), QmapError> {
    params.validate()?;
    use rand::SeedableRng;
    let first = greedy_order(model, params, false, None);
    let mut best: Option<Order> = first.as_ref().ok().cloned();
    if model.num_vars() <= ORDER_SEARCH_MAX_VARS {
        let mut rng = rand::rngs::ChaCha8Rng::seed_from_u64(0x5eed);
        for t in 0..ORDER_TRIES {
            if let Ok(o) = greedy_order(model, params, t % 3 == 2, Some(&mut rng))
                && best.as_ref().is_none_or(|b| o.2 < b.2)
            {
                best = Some(o);
            }
        }
    }
    match best {
        Some((order, clusters, _)) => Ok((order, clusters)),
        None => first.map(|(o, c, _)| (o, c)),
    }
}

/// Size of the largest cluster the min-fill order of [`exact`] would walk:
/// `(variables, entries = n^variables)`. Errors with [`QmapError::TooLarge`] past the
/// limits of `params` (it stops there). `O(V² · d²)`, no tensor allocated.
pub fn exact_cost(model: &Model, params: &ExactParams) -> Result<(usize, u128), QmapError> {
    let (_, clusters) = min_fill_order(model, params)?;
    let w = clusters.iter().map(Vec::len).max().unwrap_or(0);
    Ok((w, (model.n as u128).saturating_pow(w as u32)))
}

/// Exact marginals of `P(x) ∝ Π priors · Π ψ_f` (see the module docs).
///
/// Errors: [`QmapError::TooLarge`] when the min-fill order needs a stored message larger
/// than `params.max_factor_entries` or a cluster larger than `params.max_cluster_entries`
/// (checked before any tensor is allocated);
/// [`QmapError::Inconsistent`] when the joint is zero everywhere.
///
/// Complexity `O(V · n^w · k)` with `w` the largest cluster size and `k` the inputs per
/// cluster (zero entries of the potentials prune the enumeration).
pub fn exact(model: &Model, params: &ExactParams) -> Result<Marginals, QmapError> {
    let n = model.n;
    let nv = model.num_vars();
    let (order, clusters) = min_fill_order(model, params)?;
    let mut pos_of = vec![0usize; nv];
    for (t, &v) in order.iter().enumerate() {
        pos_of[v] = t;
    }
    // original tensors, assigned to the bucket of their earliest-eliminated variable
    let mut originals: Vec<Tensor> = Vec::new();
    let mut bucket_of: Vec<usize> = Vec::new();
    for (v, p) in model.priors.iter().enumerate() {
        if let Some(p) = p {
            originals.push(Tensor {
                vars: vec![v],
                data: p.clone(),
            });
            bucket_of.push(pos_of[v]);
        }
    }
    for f in &model.factors {
        let vars: Vec<usize> = f.vars().iter().map(|&v| v as usize).collect();
        let b = vars.iter().map(|&v| pos_of[v]).min().unwrap_or(0);
        originals.push(Tensor {
            vars,
            data: model.potentials[f.potential as usize].dense().to_vec(),
        });
        bucket_of.push(b);
    }
    let mut bucket_inputs: Vec<Vec<usize>> = vec![Vec::new(); nv];
    for (i, &b) in bucket_of.iter().enumerate() {
        bucket_inputs[b].push(i);
    }
    // tree: parent of bucket t = earliest-eliminated variable among its separator
    let sep: Vec<Vec<usize>> = clusters.iter().map(|c| c[1..].to_vec()).collect();
    let parent: Vec<Option<usize>> = sep
        .iter()
        .map(|s| s.iter().map(|&v| pos_of[v]).min())
        .collect();
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); nv];
    for (t, p) in parent.iter().enumerate() {
        if let Some(p) = p {
            children[*p].push(t);
        }
    }
    // upward pass (elimination order)
    let mut up: Vec<Option<Tensor>> = vec![None; nv];
    for t in 0..nv {
        let mut ins: Vec<&Tensor> = bucket_inputs[t].iter().map(|&i| &originals[i]).collect();
        for &c in &children[t] {
            if let Some(m) = &up[c] {
                ins.push(m);
            }
        }
        let mut m = contract(n, &clusters[t], &ins, &sep[t]);
        normalize_tensor(&mut m)?;
        up[t] = Some(m);
    }
    // downward pass (reverse order)
    let mut down: Vec<Option<Tensor>> = vec![None; nv];
    for t in (0..nv).rev() {
        for &c in &children[t] {
            let mut ins: Vec<&Tensor> = bucket_inputs[t].iter().map(|&i| &originals[i]).collect();
            if let Some(d) = &down[t] {
                ins.push(d);
            }
            for &c2 in &children[t] {
                if c2 != c
                    && let Some(m) = &up[c2]
                {
                    ins.push(m);
                }
            }
            let mut m = contract(n, &clusters[t], &ins, &sep[c]);
            normalize_tensor(&mut m)?;
            down[c] = Some(m);
        }
    }
    // beliefs
    let mut marginals = vec![Vec::new(); nv];
    for t in 0..nv {
        let mut ins: Vec<&Tensor> = bucket_inputs[t].iter().map(|&i| &originals[i]).collect();
        if let Some(d) = &down[t] {
            ins.push(d);
        }
        for &c in &children[t] {
            if let Some(m) = &up[c] {
                ins.push(m);
            }
        }
        let mut b = contract(n, &clusters[t], &ins, &[order[t]]);
        normalize_tensor(&mut b)?;
        marginals[order[t]] = b.data;
    }
    let reached = reached_set(model);
    Ok(Marginals {
        marginals,
        order,
        reached,
        iterations: 0,
        converged: true,
    })
}

/// Variables connected (through factors) to an observed variable, or observed.
fn reached_set(model: &Model) -> Vec<bool> {
    let nv = model.num_vars();
    let (off, adj) = model.adjacency();
    let mut seen: Vec<bool> = model.priors.iter().map(|p| p.is_some()).collect();
    let mut stack: Vec<usize> = (0..nv).filter(|&v| seen[v]).collect();
    while let Some(v) = stack.pop() {
        for &f in &adj[off[v]..off[v + 1]] {
            for &u in model.factors[f as usize].vars() {
                if !seen[u as usize] {
                    seen[u as usize] = true;
                    stack.push(u as usize);
                }
            }
        }
    }
    seen
}

/// Marginals by enumerating all `n^V` assignments; refuses when `n^V > max_assignments`.
/// For tests of [`exact`]. `O(n^V · (V + F))`.
pub fn brute_force(model: &Model, max_assignments: u64) -> Result<Marginals, QmapError> {
    let n = model.n;
    let nv = model.num_vars();
    let total = (n as u128).saturating_pow(nv as u32);
    if total > max_assignments as u128 {
        return Err(QmapError::TooLarge {
            needed: total,
            vars: nv,
            limit: max_assignments as u128,
        });
    }
    let mut acc = vec![vec![0.0; n]; nv];
    let mut x = vec![0usize; nv];
    let mut z = 0.0;
    for _ in 0..total {
        let mut w = 1.0;
        for (v, p) in model.priors.iter().enumerate() {
            if let Some(p) = p {
                w *= p[x[v]];
            }
        }
        if w != 0.0 {
            for f in &model.factors {
                let pot = &model.potentials[f.potential as usize];
                let idx = f.vars().iter().fold(0, |o, &v| o * n + x[v as usize]);
                w *= pot.dense()[idx];
                if w == 0.0 {
                    break;
                }
            }
        }
        if w != 0.0 {
            z += w;
            for v in 0..nv {
                acc[v][x[v]] += w;
            }
        }
        for d in x.iter_mut() {
            *d += 1;
            if *d < n {
                break;
            }
            *d = 0;
        }
    }
    if z <= 0.0 {
        return Err(QmapError::Inconsistent(
            "the priors and factors admit no joint assignment (the joint is zero everywhere)"
                .into(),
        ));
    }
    for a in acc.iter_mut() {
        a.iter_mut().for_each(|p| *p /= z);
    }
    Ok(Marginals {
        marginals: acc,
        order: Vec::new(),
        reached: reached_set(model),
        iterations: 0,
        converged: true,
    })
}

// ------------------------------------------------------------------------------------
// loopy belief propagation
// ------------------------------------------------------------------------------------

/// Parameters of [`loopy_bp`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BpParams {
    /// Damping λ: new message = (1−λ)·computed + λ·old. Default 0.5.
    pub damping: f64,
    /// Maximum number of synchronous iterations. Default 100.
    pub max_iters: usize,
    /// Stop when no message entry changes by more than this. Default 1e-6.
    pub tol: f64,
}

impl Default for BpParams {
    fn default() -> Self {
        BpParams {
            damping: 0.5,
            max_iters: 100,
            tol: 1e-6,
        }
    }
}

impl BpParams {
    /// Check every field: `damping` in [0, 1), `max_iters` in 1..=1 000 000 (the
    /// iteration bound of [`loopy_bp`]), `tol` finite and ≥ 0. O(1).
    ///
    /// # Errors
    /// [`QmapError::InvalidParam`] / [`QmapError::NonFinite`] naming the field.
    pub fn validate(&self) -> Result<(), QmapError> {
        if !self.damping.is_finite() {
            return Err(QmapError::NonFinite {
                field: "damping".into(),
            });
        }
        if !(0.0..1.0).contains(&self.damping) {
            return Err(QmapError::param("damping", "must be in [0, 1)"));
        }
        if !(1..=1_000_000).contains(&self.max_iters) {
            return Err(QmapError::param("max_iters", "must be in 1..=1000000"));
        }
        if !(self.tol.is_finite() && self.tol >= 0.0) {
            return Err(QmapError::param("tol", "must be a finite number >= 0"));
        }
        Ok(())
    }
}

/// Damped synchronous loopy belief propagation (sum-product).
///
/// Messages factor→variable start uniform; each iteration computes every
/// variable→factor message (prior × the other incoming messages, leave-one-out by prefix
/// and suffix products) and then every factor→variable message, damped. Marginals are the
/// normalised beliefs. Exact on trees; on loopy graphs an approximation that, unlike
/// greedy, uses every factor and revises observed variables too.
///
/// Complexity `O(iters · (F·nnz + E·n))`, `E` the number of factor–variable edges.
pub fn loopy_bp(model: &Model, params: &BpParams) -> Result<Marginals, QmapError> {
    params.validate()?;
    let n = model.n;
    let nv = model.num_vars();
    let nf = model.factors.len();
    let (off, adj) = model.adjacency();
    let uni = model.uniform();
    // f2v[f*3+pos], v2f[f*3+pos]
    let mut f2v: Vec<Vec<f64>> = vec![uni.clone(); nf * 3];
    let mut v2f: Vec<Vec<f64>> = vec![uni.clone(); nf * 3];
    let slot = |f: usize, v: usize| -> usize {
        let pos = model.factors[f]
            .vars()
            .iter()
            .position(|&u| u as usize == v)
            .unwrap_or(0);
        f * 3 + pos
    };
    // slot ids per variable edge, in adjacency order
    let edge_slot: Vec<usize> = (0..nv)
        .flat_map(|v| {
            adj[off[v]..off[v + 1]]
                .iter()
                .map(move |&f| (f as usize, v))
        })
        .map(|(f, v)| slot(f, v))
        .collect();
    let mut iterations = 0;
    let mut converged = false;
    let mut outs = vec![vec![0.0; n]; 3];
    let mut prefix: Vec<f64> = Vec::new();
    while iterations < params.max_iters {
        iterations += 1;
        // variable -> factor
        for v in 0..nv {
            let (lo, hi) = (off[v], off[v + 1]);
            let d = hi - lo;
            if d == 0 {
                continue;
            }
            let base: &[f64] = model.priors[v].as_deref().unwrap_or(&uni);
            // prefix[e] = base × Π_{e'<e} msg
            prefix.clear();
            prefix.extend_from_slice(base);
            for e in 0..d - 1 {
                let s = edge_slot[lo + e];
                let start = e * n;
                for x in 0..n {
                    let val = prefix[start + x] * f2v[s][x];
                    prefix.push(val);
                }
                normalize(&mut prefix[start + n..start + 2 * n]);
            }
            let mut suffix = vec![1.0; n];
            for e in (0..d).rev() {
                let s = edge_slot[lo + e];
                let out = &mut v2f[s];
                for x in 0..n {
                    out[x] = prefix[e * n + x] * suffix[x];
                }
                if normalize(out) <= 0.0 {
                    out.copy_from_slice(&uni);
                }
                for x in 0..n {
                    suffix[x] *= f2v[s][x];
                }
                normalize(&mut suffix);
            }
        }
        // factor -> variable
        let mut delta: f64 = 0.0;
        for (f, fac) in model.factors.iter().enumerate() {
            let a = fac.arity as usize;
            let pot = &model.potentials[fac.potential as usize];
            let ins: Vec<&[f64]> = (0..a).map(|p| v2f[f * 3 + p].as_slice()).collect();
            pot.messages_all(&ins, &mut outs[..a])?;
            for (p, o) in outs.iter_mut().enumerate().take(a) {
                if normalize(o) <= 0.0 {
                    o.copy_from_slice(&uni);
                }
                let old = &mut f2v[f * 3 + p];
                for x in 0..n {
                    let nw = (1.0 - params.damping) * o[x] + params.damping * old[x];
                    delta = delta.max((nw - old[x]).abs());
                    old[x] = nw;
                }
                normalize(old);
            }
        }
        if delta < params.tol {
            converged = true;
            break;
        }
    }
    // beliefs
    let mut marginals = Vec::with_capacity(nv);
    for v in 0..nv {
        let mut b = model.priors[v].clone().unwrap_or_else(|| uni.clone());
        for &s in &edge_slot[off[v]..off[v + 1]] {
            for x in 0..n {
                b[x] *= f2v[s][x];
            }
            normalize(&mut b);
        }
        if normalize(&mut b) <= 0.0 {
            return Err(QmapError::Inconsistent(format!(
                "loopy BP: the messages into variable {v} contradict each other"
            )));
        }
        marginals.push(b);
    }
    Ok(Marginals {
        marginals,
        order: Vec::new(),
        reached: reached_set(model),
        iterations,
        converged,
    })
}

/// Kullback–Leibler divergence `KL(p ‖ q) = Σ p ln(p/q)` (natural log), with `q` floored
/// at `1e-12` so that a zero in `q` gives a large finite value. `O(n)`.
pub fn kl_divergence(p: &[f64], q: &[f64]) -> f64 {
    p.iter()
        .zip(q)
        .filter(|(a, _)| **a > 0.0)
        .map(|(a, b)| a * (a / b.max(1e-12)).ln())
        .sum::<f64>()
        .max(0.0)
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;

    /// The test-vectors potential: ∝ 4(a−1)+2(b−1)+c for a, b, c ∈ {1, 2}.
    fn tv_potential() -> Arc<Potential> {
        let mut d = Vec::new();
        for a in 0..2 {
            for b in 0..2 {
                for c in 0..2 {
                    d.push((4 * a + 2 * b + c + 1) as f64 / 36.0);
                }
            }
        }
        Arc::new(Potential::new(2, 3, d).unwrap())
    }

    fn graph2() -> Model {
        let mut m = Model::new(2);
        let pot = m.add_potential(tv_potential()).unwrap();
        let priors: [Option<[f64; 2]>; 9] = [
            Some([0.2, 0.8]),
            Some([0.25, 0.75]),
            None,
            Some([1.0, 0.0]),
            None,
            None,
            None,
            None,
            None,
        ];
        for p in &priors {
            m.add_var(p.as_ref().map(|p| &p[..])).unwrap();
        }
        for f in [[1, 2, 3], [2, 3, 4], [3, 4, 5], [5, 6, 7], [4, 5, 8]] {
            let v: Vec<usize> = f.iter().map(|x| x - 1).collect();
            m.add_factor(&v, pot).unwrap();
        }
        m
    }

    fn graph1() -> Model {
        let mut m = Model::new(2);
        let pot = m.add_potential(tv_potential()).unwrap();
        m.add_var(Some(&[0.2, 0.8])).unwrap();
        m.add_var(Some(&[0.7, 0.3])).unwrap();
        m.add_var(None).unwrap();
        m.add_factor(&[0, 1, 2], pot).unwrap();
        m
    }

    #[test]
    fn vector1_greedy_and_exact() {
        let m = graph1();
        let g = greedy(&m).unwrap();
        assert!((g.marginals[2][0] - 0.4528).abs() < 5e-5);
        assert_eq!(g.marginals[0], vec![0.2, 0.8]);
        let e = exact(&m, &ExactParams::default()).unwrap();
        let want = [0.0792, 0.6208, 0.4528];
        for v in 0..3 {
            assert!(
                (e.marginals[v][0] - want[v]).abs() < 5e-5,
                "{v}: {:?}",
                e.marginals[v]
            );
        }
    }

    #[test]
    fn vector2_greedy_isc_decay_exact() {
        let m = graph2();
        let g = greedy(&m).unwrap();
        let want = [
            0.2000, 0.2500, 0.2143, 1.0000, 0.3000, 0.4057, 0.4545, 0.4138, 0.5000,
        ];
        let want_isc = [
            0.2781, 0.1887, 0.2504, 1.0, 0.1187, 0.0258, 0.0060, 0.0216, 0.0,
        ];
        for v in 0..9 {
            assert!((g.marginals[v][0] - want[v]).abs() < 5e-5, "greedy {v}");
            assert!(
                (isc_of(&g.marginals[v]) - want_isc[v]).abs() < 5e-5,
                "isc {v}"
            );
        }
        assert!(!g.reached[8]);
        let init: Vec<Option<f64>> = (0..9).map(|v| m.prior(v).map(isc_of)).collect();
        let d = decay(&m, &init, 0.5).unwrap();
        let want_d = [
            0.2781, 0.1887, 0.5, 1.0, 0.5625, 0.28125, 0.3164, 0.5859, 0.0,
        ];
        for v in 0..9 {
            assert!(
                (d.level[v] - want_d[v]).abs() < 5e-5,
                "decay {v}: {}",
                d.level[v]
            );
        }
        let e = exact(&m, &ExactParams::default()).unwrap();
        let want_e = [
            0.1058, 0.0857, 0.1560, 1.0000, 0.1138, 0.4091, 0.4545, 0.4177, 0.5000,
        ];
        let b = brute_force(&m, 1 << 20).unwrap();
        for v in 0..9 {
            assert!((e.marginals[v][0] - want_e[v]).abs() < 5e-5, "exact {v}");
            for x in 0..2 {
                assert!((e.marginals[v][x] - b.marginals[v][x]).abs() < 1e-12);
            }
        }
        // loopy BP on this tree-like graph: closer to exact than greedy
        let bp = loopy_bp(&m, &BpParams::default()).unwrap();
        let err = |mm: &Marginals| {
            (0..9)
                .map(|v| (mm.marginals[v][0] - e.marginals[v][0]).abs())
                .fold(0.0, f64::max)
        };
        assert!(err(&bp) < err(&g), "bp {} greedy {}", err(&bp), err(&g));
    }

    #[test]
    fn exact_refuses_past_limit() {
        let m = graph2();
        let r = exact(
            &m,
            &ExactParams {
                max_factor_entries: 2,
                ..ExactParams::default()
            },
        );
        assert!(matches!(r, Err(QmapError::TooLarge { .. })));
    }

    #[test]
    fn exact_matches_brute_force_on_random_loopy_models() {
        use rand::{RngExt, SeedableRng, rngs::ChaCha8Rng};
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for trial in 0..30 {
            let n = 3;
            let nv = 6;
            let mut m = Model::new(n);
            let dense: Vec<f64> = (0..27)
                .map(|_| {
                    if rng.random::<f64>() < 0.3 {
                        0.0
                    } else {
                        rng.random::<f64>()
                    }
                })
                .collect();
            let pot = m
                .add_potential(Arc::new(Potential::new(n, 3, dense).unwrap()))
                .unwrap();
            let pair: Vec<f64> = (0..9).map(|_| rng.random::<f64>()).collect();
            let pot2 = m
                .add_potential(Arc::new(Potential::new(n, 2, pair).unwrap()))
                .unwrap();
            for _ in 0..nv {
                if rng.random::<f64>() < 0.4 {
                    let p: Vec<f64> = (0..n).map(|_| rng.random::<f64>() + 0.01).collect();
                    m.add_var(Some(&p)).unwrap();
                } else {
                    m.add_var(None).unwrap();
                }
            }
            for _ in 0..5 {
                let mut vs: Vec<usize> = Vec::new();
                while vs.len() < 3 {
                    let v = rng.random_range(0..nv);
                    if !vs.contains(&v) {
                        vs.push(v);
                    }
                }
                m.add_factor(&vs, pot).unwrap();
            }
            m.add_factor(&[0, 1], pot2).unwrap();
            let b = match brute_force(&m, 1 << 20) {
                Ok(b) => b,
                Err(QmapError::Inconsistent(_)) => {
                    assert!(matches!(
                        exact(&m, &ExactParams::default()),
                        Err(QmapError::Inconsistent(_))
                    ));
                    continue;
                }
                Err(e) => panic!("{e}"),
            };
            let e = exact(&m, &ExactParams::default()).unwrap();
            for v in 0..nv {
                for x in 0..n {
                    assert!(
                        (e.marginals[v][x] - b.marginals[v][x]).abs() < 1e-9,
                        "trial {trial}"
                    );
                }
            }
        }
    }

    #[test]
    fn message_matches_dense_definition() {
        let pot = tv_potential();
        let a = [0.3, 0.7];
        let b = [0.6, 0.4];
        let c = [0.1, 0.9];
        let ins = [Some(&a[..]), Some(&b[..]), Some(&c[..])];
        for t in 0..3 {
            let mut out = [0.0; 2];
            pot.message(&ins, t, &mut out).unwrap();
            let mut want = [0.0; 2];
            for i in 0..2 {
                for j in 0..2 {
                    for k in 0..2 {
                        let x = [i, j, k];
                        let mut w = pot.dense()[i * 4 + j * 2 + k];
                        for (p, v) in [a, b, c].iter().enumerate() {
                            if p != t {
                                w *= v[x[p]];
                            }
                        }
                        want[x[t]] += w;
                    }
                }
            }
            assert!((out[0] - want[0]).abs() < 1e-15 && (out[1] - want[1]).abs() < 1e-15);
            // one uniform input
            for u in (0..3).filter(|&u| u != t) {
                let mut ins2 = ins;
                ins2[u] = None;
                let mut ins3 = ins;
                let half = [0.5, 0.5];
                ins3[u] = Some(&half[..]);
                let (mut o2, mut o3) = ([0.0; 2], [0.0; 2]);
                pot.message(&ins2, t, &mut o2).unwrap();
                pot.message(&ins3, t, &mut o3).unwrap();
                assert!((o2[0] / (o2[0] + o2[1]) - o3[0] / (o3[0] + o3[1])).abs() < 1e-15);
            }
        }
    }
}
