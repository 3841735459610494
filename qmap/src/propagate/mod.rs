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

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::error::QmapError;

mod bp;
mod brute;
mod exact;
mod greedy;

pub use bp::{BpParams, loopy_bp};
pub use brute::brute_force;
pub use exact::{ExactParams, exact, exact_cost};
pub use greedy::{DecayLevels, decay, greedy};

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
mod tests;
