//! Damped synchronous loopy belief propagation (sum-product).

use serde::{Deserialize, Serialize};

use super::{Marginals, Model, normalize, reached_set};
use crate::error::QmapError;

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
