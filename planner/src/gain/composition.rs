//! One step of the decay composition model: the level an unseen triplet receives from two
//! known ones sharing a pair, densely over landmark ids and sparsely over the pair index.

use super::record::{TripletKey, canonical};
use rustc_hash::FxHashMap;
use std::collections::BTreeMap;

/// One-step decay-model composition level of every unseen triplet among `ids`, given
/// ISC levels of the known ones (`known`, canonical keys). O(U·n).
pub fn composition_levels(
    ids: &[u32],
    known: &BTreeMap<TripletKey, f64>,
    alpha: f64,
) -> BTreeMap<TripletKey, f64> {
    let mut out = BTreeMap::new();
    let n = ids.len();
    let get = |a: u32, b: u32, c: u32| {
        canonical(a, b, c)
            .and_then(|k| known.get(&k).copied())
            .unwrap_or(0.0)
    };
    for i in 0..n {
        for j in i + 1..n {
            for k in j + 1..n {
                let key = [ids[i], ids[j], ids[k]];
                if known.get(&key).is_some_and(|v| *v > 0.0) {
                    continue;
                }
                let t = [ids[i], ids[j], ids[k]];
                let mut best: f64 = 0.0;
                for &w in ids {
                    if t.contains(&w) {
                        continue;
                    }
                    for bi in 0..3 {
                        let b = t[bi];
                        let a = t[(bi + 1) % 3];
                        let d = t[(bi + 2) % 3];
                        let l1 = get(a, b, w);
                        let l2 = get(b, w, d);
                        if l1 > 0.0 && l2 > 0.0 {
                            best = best.max((1.0 - alpha * alpha) * (l1 + l2) / 2.0);
                        }
                    }
                }
                if best > 0.0 {
                    out.insert(key, best);
                }
            }
        }
    }
    out
}

/// A triplet by its three landmark indices, sorted ascending.
pub(super) type Tri = [usize; 3];

/// The sorted triple {i, j, k} (three comparisons at most; a slice sort is several times
/// slower on the hot paths that call this per source and target).
#[inline]
pub(super) fn sort3(i: usize, j: usize, k: usize) -> Tri {
    let (a, b) = if i <= j { (i, j) } else { (j, i) };
    if k >= b {
        [a, b, k]
    } else if k >= a {
        [a, k, b]
    } else {
        [k, a, b]
    }
}

/// The three landmark pairs of a sorted triple, each with the remaining landmark.
pub(super) fn tri_pairs(t: Tri) -> [([usize; 2], usize); 3] {
    [
        ([t[0], t[1]], t[2]),
        ([t[0], t[2]], t[1]),
        ([t[1], t[2]], t[0]),
    ]
}

/// One-step decay-model composition level of every unseen triplet reachable from two known
/// ones sharing a pair (the sparse form of [`composition_levels`], on sorted indices): for
/// each pair (b, w) and each two known triplets {a, b, w}, {d, b, w} on it, the targets
/// {a, b, d} and {a, w, d} get `(1 − α²)·(l₁ + l₂)/2`; each target keeps its best, known
/// triplets are left out. `pairs` is the pair index of the known triplets (level > 0):
/// for each pair, the third landmarks and levels, sorted by the third. O(Σ_pairs m_p²).
pub(super) fn sparse_composition_levels(
    pairs: &FxHashMap<[usize; 2], Vec<(usize, f64)>>,
    alpha: f64,
) -> FxHashMap<Tri, f64> {
    use rayon::prelude::*;
    let f = 1.0 - alpha * alpha;
    // The pairs in one chunk per worker, of about equal work (m_p² each); each chunk keeps
    // its best per target, and the chunks are merged by maximum (the result does not
    // depend on the split).
    let lists: Vec<_> = pairs.iter().collect();
    let keep_max = |out: &mut FxHashMap<Tri, f64>, target: Tri, v: f64| {
        let e = out.entry(target).or_insert(0.0);
        if v > *e {
            *e = v;
        }
    };
    let work: Vec<usize> = lists.iter().map(|(_, l)| l.len() * l.len()).collect();
    let total: usize = work.iter().sum();
    let chunks = rayon::current_num_threads().max(1);
    let mut bounds = vec![0usize];
    let mut acc = 0usize;
    for (i, w) in work.iter().enumerate() {
        acc += w;
        if acc * chunks >= total * bounds.len() && bounds.len() < chunks {
            bounds.push(i + 1);
        }
    }
    bounds.push(lists.len());
    // A target {a, b, d} is known exactly when d is a third of the pair {a, b}: for each
    // source a, the thirds of {a, b} and {a, w} are walked beside the ascending d.
    let empty: Vec<(usize, f64)> = Vec::new();
    let thirds = |x: usize, y: usize| pairs.get(&[x.min(y), x.max(y)]).unwrap_or(&empty);
    let parts: Vec<FxHashMap<Tri, f64>> = bounds
        .windows(2)
        .collect::<Vec<_>>()
        .par_iter()
        .map(|r| {
            let mut out: FxHashMap<Tri, f64> = FxHashMap::default();
            for &(&[b, w], list) in &lists[r[0]..r[1]] {
                for (x, &(a, l1)) in list.iter().enumerate() {
                    let (on_ab, on_aw) = (thirds(a, b), thirds(a, w));
                    let (mut i, mut j) = (0usize, 0usize);
                    for &(d, l2) in &list[x + 1..] {
                        while i < on_ab.len() && on_ab[i].0 < d {
                            i += 1;
                        }
                        while j < on_aw.len() && on_aw[j].0 < d {
                            j += 1;
                        }
                        let v = f * (l1 + l2) / 2.0;
                        if !(i < on_ab.len() && on_ab[i].0 == d) {
                            keep_max(&mut out, sort3(a, b, d), v);
                        }
                        if !(j < on_aw.len() && on_aw[j].0 == d) {
                            keep_max(&mut out, sort3(a, w, d), v);
                        }
                    }
                }
            }
            out
        })
        .collect();
    let mut parts = parts.into_iter();
    let mut out = parts.next().unwrap_or_default();
    for mut y in parts {
        if out.len() < y.len() {
            std::mem::swap(&mut out, &mut y);
        }
        for (t, v) in y {
            keep_max(&mut out, t, v);
        }
    }
    out
}
