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

/// The thirds of a landmark pair with their levels, sorted by the third.
type Thirds = [(usize, f64)];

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
/// for each pair, the third landmarks and levels, sorted by the third.
///
/// Walked by hinge: a target {a, b, d} raised through the pair (b, w) holds b, and its two
/// sources are the known triplets {a, b, w} and {w, b, d}. So for each landmark b (the
/// hinge) and each pair (a, b), the thirds w of (a, b) and then the thirds d > a of (w, b)
/// give the target's candidates; they are kept in an array over d (the known thirds of
/// (a, b) marked beside it), so that each target meets one hash insert per hinge instead
/// of one per pair of sources. The hinges run in parallel in chunks of about equal work;
/// the result is a maximum, so it does not depend on the split. O(Σ_pairs m_p² + T) for
/// m_p known triplets on pair p and T targets.
pub(super) fn sparse_composition_levels(
    pairs: &FxHashMap<[usize; 2], Vec<(usize, f64)>>,
    alpha: f64,
) -> FxHashMap<Tri, f64> {
    use rayon::prelude::*;
    let f = 1.0 - alpha * alpha;
    let n = pairs.keys().map(|p| p[0].max(p[1]) + 1).max().unwrap_or(0);
    // The pairs of each landmark: the other landmark and the pair's thirds.
    let mut partners: Vec<Vec<(usize, &Thirds)>> = vec![Vec::new(); n];
    for (&[x, y], list) in pairs {
        partners[x].push((y, list));
        partners[y].push((x, list));
    }
    for p in &mut partners {
        p.sort_unstable_by_key(|e| e.0);
    }
    // The hinges in one chunk per worker, of about equal work (Σ m² over their pairs).
    let work: Vec<usize> = partners
        .iter()
        .map(|p| p.iter().map(|(_, l)| l.len() * l.len()).sum())
        .collect();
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
    bounds.push(n);
    let parts: Vec<Vec<(Tri, f64)>> = bounds
        .windows(2)
        .collect::<Vec<_>>()
        .par_iter()
        .map(|r| {
            let mut out: Vec<(Tri, f64)> = Vec::new();
            let mut best = vec![f64::NEG_INFINITY; n];
            let mut known = vec![false; n];
            let mut thirds_with_b: Vec<&Thirds> = vec![&[]; n];
            let mut touched: Vec<usize> = Vec::new();
            for (b, around) in partners.iter().enumerate().take(r[1]).skip(r[0]) {
                for &(x, list) in around {
                    thirds_with_b[x] = list;
                }
                for &(a, on_ab) in around {
                    for &(t, _) in on_ab {
                        known[t] = true;
                    }
                    for &(w, l1) in on_ab {
                        let on_wb = thirds_with_b[w];
                        let from = on_wb.partition_point(|e| e.0 <= a);
                        for &(d, l2) in &on_wb[from..] {
                            if known[d] {
                                continue;
                            }
                            let v = f * (l1 + l2) / 2.0;
                            if best[d] == f64::NEG_INFINITY {
                                touched.push(d);
                            }
                            if v > best[d] {
                                best[d] = v;
                            }
                        }
                    }
                    for &d in &touched {
                        out.push((sort3(a, b, d), best[d]));
                        best[d] = f64::NEG_INFINITY;
                    }
                    touched.clear();
                    for &(t, _) in on_ab {
                        known[t] = false;
                    }
                }
                for &(x, _) in around {
                    thirds_with_b[x] = &[];
                }
            }
            out
        })
        .collect();
    let mut out: FxHashMap<Tri, f64> = FxHashMap::default();
    out.reserve(parts.iter().map(Vec::len).sum::<usize>() / 2);
    for (t, v) in parts.into_iter().flatten() {
        let e = out.entry(t).or_insert(0.0);
        if v > *e {
            *e = v;
        }
    }
    out
}
