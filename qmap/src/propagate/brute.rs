//! Exact marginals by enumerating every joint assignment (tests; tiny models only).

use super::{Marginals, Model, reached_set};
use crate::error::QmapError;

/// Marginals by enumerating all `n^V` assignments; refuses when `n^V > max_assignments`.
/// For tests of [`exact`](fn@super::exact). `O(n^V · (V + F))`.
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
