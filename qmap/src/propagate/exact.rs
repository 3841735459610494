//! Exact marginals by variable elimination on the bucket (clique) tree: a min-fill
//! elimination order, dense messages over separators, clusters walked depth-first.

use serde::{Deserialize, Serialize};

use super::{Marginals, Model, reached_set};
use crate::error::QmapError;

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
