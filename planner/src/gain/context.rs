//! The per-decision gain context and stage A (the surrogate) of the two-stage scorer.

use super::composition::{Tri, sort3, sparse_composition_levels, tri_pairs};
use super::params::GainParams;
use super::record::{TripletKey, TripletMap, TripletRecord};
use super::surrogate::{
    LandmarkGauss, NoiseBank, add_view_information, surrogate_from_information, view_information,
};
use super::terms::GainTerms;
use crate::error::PlannerError;
use crate::geom::dist;
use rustc_hash::FxHashMap;
use std::collections::BTreeMap;
use std::sync::{Arc, RwLock};

/// Per-decision precomputation shared by all candidates: landmark samples from the belief
/// (common random numbers), the present and composed ISC levels of the known triplets and
/// an index of the known triplets by landmark pair. Everything is stored sparsely, per
/// triplet that has a record or a level (hash maps keyed by the sorted landmark indices),
/// so memory grows with the triplets the map knows, not with n³; the present surrogate
/// ISC of a triplet is computed the first time a candidate sees it and cached. Build
/// O(R·S_o·S_i + Σ_pairs m_p²) for R records without a host ISC and m_p known triplets on
/// pair p; then [`GainContext::gain`] per candidate.
pub struct GainContext<'a> {
    pub(super) params: &'a GainParams,
    pub(super) bank: NoiseBank,
    pub(super) index: BTreeMap<u32, usize>,
    /// `outer[i][s]`: landmark i's position in outer sample s.
    pub(super) outer: Vec<Vec<[f64; 2]>>,
    /// Present ISC level per triplet (host ISC, else the surrogate's for recorded ones);
    /// only levels > 0 are stored.
    pub(super) levels: FxHashMap<Tri, f64>,
    /// Composition level of unseen triplets now (only levels > 0).
    pub(super) composed: FxHashMap<Tri, f64>,
    /// Present surrogate ISC per triplet and its landmarks' information sums per outer
    /// draw, computed on first use (a pure function of the triplet, so the cache does not
    /// change any result; a candidate's view then adds one rank-one term per landmark).
    pre: RwLock<FxHashMap<Tri, Arc<PreSurrogate>>>,
    /// Record of each recorded triplet.
    pub(super) rec: FxHashMap<Tri, &'a TripletRecord>,
    /// Known triplets (level > 0) by each of their three landmark pairs: the third
    /// landmark and the level, sorted by the third.
    pub(super) pairs: FxHashMap<[usize; 2], Vec<(usize, f64)>>,
    /// Every recorded view position, by grid cell of side `spacing`: a candidate with no
    /// recorded view within the spacing skips the per-triplet redundancy test.
    view_grid: FxHashMap<[i64; 2], Vec<[f64; 2]>>,
    /// Triplets whose present ISC is at least this are not re-evaluated
    /// ([`GainParams::saturation`]).
    pub saturation: f64,
    /// Landmark ids by dense index.
    pub(super) ids: Vec<u32>,
    /// Landmark Gaussians by dense index.
    pub(super) gauss: Vec<LandmarkGauss>,
    /// The map's view spacing: a view closer than this to a recorded view of a triplet
    /// adds nothing to it (the host does not take it).
    pub(super) spacing: f64,
}

impl<'a> GainContext<'a> {
    /// Precompute for a decision. `max_range` is the camera's range (kept for the callers;
    /// the triplets a candidate can see come with each query).
    pub fn new(
        landmarks: &BTreeMap<u32, LandmarkGauss>,
        map: &'a TripletMap,
        params: &'a GainParams,
        max_range: f64,
    ) -> Self {
        let _ = max_range;
        let bank = NoiseBank::new(params);
        let ids: Vec<u32> = landmarks.keys().copied().collect();
        let index: BTreeMap<u32, usize> = ids.iter().enumerate().map(|(i, &id)| (id, i)).collect();
        let outer: Vec<Vec<[f64; 2]>> = ids
            .iter()
            .enumerate()
            .map(|(i, id)| {
                let g = landmarks[id];
                bank.outer
                    .iter()
                    .map(|z| {
                        // Different landmarks use different components of the draw.
                        let (a, b) = match i % 3 {
                            0 => (z[0], z[1]),
                            1 => (z[2], z[3]),
                            _ => (z[4], z[5]),
                        };
                        let rot = (i / 3) as f64 * 0.7;
                        let (sr, cr) = rot.sin_cos();
                        g.sample(cr * a - sr * b, sr * a + cr * b)
                    })
                    .collect()
            })
            .collect();
        let mut ctx = GainContext {
            params,
            bank,
            index,
            outer,
            levels: FxHashMap::default(),
            composed: FxHashMap::default(),
            pre: RwLock::new(FxHashMap::default()),
            rec: FxHashMap::default(),
            pairs: FxHashMap::default(),
            view_grid: FxHashMap::default(),
            saturation: params.saturation,
            gauss: ids.iter().map(|id| landmarks[id]).collect(),
            ids,
            spacing: map.min_view_spacing,
        };
        let mut recorded: Vec<(Tri, &'a TripletRecord)> = Vec::with_capacity(map.records.len());
        for (k, r) in &map.records {
            if let (Some(&i), Some(&j), Some(&l)) = (
                ctx.index.get(&k[0]),
                ctx.index.get(&k[1]),
                ctx.index.get(&k[2]),
            ) {
                recorded.push((sort3(i, j, l), r));
            }
        }
        ctx.rec = recorded.iter().copied().collect();
        // Present levels: the host's ISC where given, else the surrogate's present ISC of a
        // recorded triplet (so composition works without a host qualitative map).
        use rayon::prelude::*;
        let lv: Vec<(Tri, f64)> = recorded
            .par_iter()
            .map(|(t, r)| {
                let v = match r.isc {
                    Some(v) => v,
                    None if r.views.is_empty() => 0.0,
                    None => ctx.pre_isc(*t),
                };
                (*t, v)
            })
            .collect();
        ctx.levels = lv.iter().copied().filter(|(_, v)| *v > 0.0).collect();
        let mut pairs: FxHashMap<[usize; 2], Vec<(usize, f64)>> = FxHashMap::default();
        for &(t, v) in lv.iter().filter(|(_, v)| *v > 0.0) {
            for (p, third) in tri_pairs(t) {
                pairs.entry(p).or_default().push((third, v));
            }
        }
        for list in pairs.values_mut() {
            list.sort_by_key(|e| e.0);
        }
        ctx.pairs = pairs;
        ctx.composed = sparse_composition_levels(&ctx.pairs, params.alpha);
        if ctx.spacing > 0.0 {
            // Each distinct position once (the triplets seen from one keyframe share it).
            let mut distinct: rustc_hash::FxHashSet<[u64; 2]> = rustc_hash::FxHashSet::default();
            for (_, r) in &recorded {
                for v in &r.views {
                    if distinct.insert([v[0].to_bits(), v[1].to_bits()]) {
                        ctx.view_grid.entry(ctx.cell(*v)).or_default().push(*v);
                    }
                }
            }
        }
        ctx
    }

    /// The view-grid cell of a position.
    fn cell(&self, p: [f64; 2]) -> [i64; 2] {
        [
            (p[0] / self.spacing).floor() as i64,
            (p[1] / self.spacing).floor() as i64,
        ]
    }

    /// Whether some recorded view lies closer than the map's spacing to `q`. O(k) for k
    /// views in the 3×3 cells around `q`.
    fn near_a_view(&self, q: [f64; 2]) -> bool {
        if self.spacing <= 0.0 {
            return false;
        }
        let [cx, cy] = self.cell(q);
        (-1..=1).any(|dx| {
            (-1..=1).any(|dy| {
                self.view_grid
                    .get(&[cx + dx, cy + dy])
                    .is_some_and(|vs| vs.iter().any(|v| dist(*v, q) < self.spacing))
            })
        })
    }

    /// The open-target lists ([`OpenLists`]) of every (pair, third) of the triplets in
    /// `changed` (all candidates' changed triplets of a batch): for the pair (b, w) and the
    /// third landmark a, the known thirds d on the pair whose composition targets
    /// {a, b, d} / {a, w, d} are not known, with their present composition levels. In a
    /// well-observed map most targets of two known triplets are known themselves; the
    /// composed gain of a candidate then visits only the open ones. A target {a, b, d} is
    /// known exactly when d is a third of the pair (a, b), so the known ones are found by
    /// walking the thirds of (a, b) and (a, w) beside the ascending d. Built once per batch
    /// for the pairs the candidates touch, in parallel (the result is in key order,
    /// independent of the thread count). O(P·m) for P distinct (pair, third) keys and m
    /// known triplets per pair.
    pub(super) fn open_lists<'c>(&self, changed: impl Iterator<Item = &'c Tri>) -> OpenLists {
        use rayon::prelude::*;
        // Distinct keys, packed as (b, w, a) for a cheap sort.
        let mut packed: Vec<u128> = changed
            .flat_map(|&t| tri_pairs(t))
            .map(|([b, w], a)| pack_tri([b, w, a]))
            .collect();
        packed.par_sort_unstable();
        packed.dedup();
        let now = |target: Tri| self.composed.get(&target).copied().unwrap_or(0.0);
        let lists: Vec<(u128, Vec<OpenSource>)> = packed
            .par_iter()
            .filter_map(|&k| {
                let ([b, w], a) = unpack_pair_third(k);
                let list = self.pairs.get(&[b, w])?;
                let (on_ab, on_aw) = (self.thirds(a, b), self.thirds(a, w));
                let (mut i, mut j) = (0usize, 0usize);
                let mut open = Vec::new();
                for &(d, level) in list {
                    if d == a {
                        continue;
                    }
                    while i < on_ab.len() && on_ab[i].0 < d {
                        i += 1;
                    }
                    while j < on_aw.len() && on_aw[j].0 < d {
                        j += 1;
                    }
                    let known_abd = i < on_ab.len() && on_ab[i].0 == d;
                    let known_awd = j < on_aw.len() && on_aw[j].0 == d;
                    if known_abd && known_awd {
                        continue;
                    }
                    let level_of = |known: bool, x: usize| {
                        if known {
                            f64::INFINITY
                        } else {
                            now(sort3(a, x, d))
                        }
                    };
                    open.push(OpenSource {
                        d: d as u32,
                        level,
                        now: [level_of(known_abd, b), level_of(known_awd, w)],
                    });
                }
                (!open.is_empty()).then_some((k, open))
            })
            .collect();
        let mut index: FxHashMap<u128, (u32, u32)> = FxHashMap::default();
        index.reserve(lists.len());
        let mut sources: Vec<OpenSource> =
            Vec::with_capacity(lists.iter().map(|l| l.1.len()).sum());
        for (k, list) in lists {
            index.insert(k, (sources.len() as u32, list.len() as u32));
            sources.extend(list);
        }
        OpenLists { index, sources }
    }

    /// The known thirds of the pair {x, y} with their levels, sorted by the third (empty
    /// when none). O(1) expected.
    fn thirds(&self, x: usize, y: usize) -> &[(usize, f64)] {
        self.pairs
            .get(&[x.min(y), x.max(y)])
            .map(Vec::as_slice)
            .unwrap_or(&[])
    }

    /// Present level of a triplet (0 when unknown).
    pub(super) fn level(&self, t: &Tri) -> f64 {
        self.levels.get(t).copied().unwrap_or(0.0)
    }

    /// Present surrogate ISC of a sorted triplet (cached).
    pub(super) fn pre_isc(&self, t: Tri) -> f64 {
        self.pre_surrogate(t).isc
    }

    /// The present surrogate of a sorted triplet (cached): ISC and information sums.
    fn pre_surrogate(&self, t: Tri) -> Arc<PreSurrogate> {
        if let Some(v) = self.pre.read().ok().and_then(|m| m.get(&t).cloned()) {
            return v;
        }
        let v = Arc::new(self.compute_pre_surrogate(t));
        if let Ok(mut m) = self.pre.write() {
            m.insert(t, Arc::clone(&v));
        }
        v
    }

    /// The present surrogate of a sorted triplet from its recorded views. O(S_o·S_i).
    fn compute_pre_surrogate(&self, t: Tri) -> PreSurrogate {
        let empty: Vec<[f64; 2]> = Vec::new();
        let views = self.rec.get(&t).map(|r| &r.views).unwrap_or(&empty);
        let ns = self.bank.outer.len();
        let mut info = Vec::with_capacity(ns);
        let mut acc = 0.0;
        for s in 0..ns {
            let pos = [
                self.outer[t[0]][s],
                self.outer[t[1]][s],
                self.outer[t[2]][s],
            ];
            let m = pos.map(|l| view_information(l, views, self.params));
            acc += surrogate_from_information(pos, m, self.params, &self.bank);
            info.push(m);
        }
        PreSurrogate {
            isc: acc / ns as f64,
            info,
        }
    }

    /// Surrogate ISC of a sorted triplet `ix` with its recorded views (summed in `pre`)
    /// and a view from `q`, averaged over the outer draws. O(S_o·S_i).
    fn surrogate_with_view(&self, ix: Tri, pre: &PreSurrogate, q: [f64; 2]) -> f64 {
        let ns = self.bank.outer.len();
        let mut acc = 0.0;
        for s in 0..ns {
            let pos = [
                self.outer[ix[0]][s],
                self.outer[ix[1]][s],
                self.outer[ix[2]][s],
            ];
            let mut m = pre.info[s];
            for j in 0..3 {
                add_view_information(&mut m[j], pos[j], q, self.params);
            }
            acc += surrogate_from_information(pos, m, self.params, &self.bank);
        }
        acc / ns as f64
    }

    /// Stage-A (present ISC, expected posterior ISC) of a triplet (any order of its
    /// indices) for a view from `q`. A triplet whose host ISC is saturated is answered
    /// without its surrogate. O(S_o·S_i) once the triplet's information is cached.
    pub(super) fn posterior_idx(&self, ix: [usize; 3], q: [f64; 2]) -> (f64, f64) {
        let t = sort3(ix[0], ix[1], ix[2]);
        self.posterior_with(t, q, |t| self.pre_surrogate(t))
    }

    /// [`GainContext::posterior_idx`] of a sorted triplet, its present surrogate from
    /// `pre` (called only when the host's ISC is not saturated).
    fn posterior_with<P: std::ops::Deref<Target = PreSurrogate>>(
        &self,
        t: Tri,
        q: [f64; 2],
        pre: impl FnOnce(Tri) -> P,
    ) -> (f64, f64) {
        let host = self.rec.get(&t).and_then(|r| r.isc);
        if let Some(h) = host
            && h >= self.saturation
        {
            return (h, h);
        }
        let pre = pre(t);
        let s_pre = pre.isc;
        let present = host.unwrap_or(s_pre);
        if present >= self.saturation {
            return (present, present);
        }
        let s_post = self.surrogate_with_view(t, &pre, q).max(s_pre);
        let resid = if s_pre < 1.0 - 1e-9 {
            ((1.0 - s_post) / (1.0 - s_pre)).clamp(0.0, 1.0)
        } else {
            1.0
        };
        let resid = resid.min(1.0 - self.params.min_view_gain.clamp(0.0, 1.0));
        (present, 1.0 - (1.0 - present) * resid)
    }

    /// The belief indices of a triplet's landmarks; an error names an unknown one.
    pub(super) fn key_index(&self, key: &TripletKey) -> Result<[usize; 3], PlannerError> {
        let g = |id: u32| {
            self.index
                .get(&id)
                .copied()
                .ok_or(PlannerError::UnknownLandmark(id))
        };
        Ok([g(key[0])?, g(key[1])?, g(key[2])?])
    }

    /// (present ISC, expected posterior ISC) of a triplet for a view from `q`.
    pub fn triplet_posterior(
        &self,
        key: &TripletKey,
        q: [f64; 2],
    ) -> Result<(f64, f64), PlannerError> {
        Ok(self.posterior_idx(self.key_index(key)?, q))
    }

    /// The triplets among `visible` (ids; unknown ids ignored) that a view from `q` can
    /// change, with the number of triplets in view. Left out: triplets with a recorded view
    /// closer than the map's spacing to `q` (a view there adds nothing; not counted),
    /// triplets whose present level is saturated (no gain; counted), and beyond
    /// [`GainParams::scored_triplets`] the better known ones (the lowest present levels are
    /// kept, ties by key; counted). The kept ones come in key order.
    /// O(T_v·V + M·log M) for T_v triplets in view, V recorded views near `q` and M kept.
    pub(super) fn visible_open(&self, q: [f64; 2], visible: &[u32]) -> (usize, Vec<Tri>) {
        let mut vi: Vec<usize> = visible
            .iter()
            .filter_map(|id| self.index.get(id).copied())
            .collect();
        vi.sort_unstable();
        vi.dedup();
        let mut in_view = 0usize;
        let mut open: Vec<(f64, Tri)> = Vec::new();
        let near = self.near_a_view(q);
        for a in 0..vi.len() {
            for b in a + 1..vi.len() {
                for c in b + 1..vi.len() {
                    let t = [vi[a], vi[b], vi[c]];
                    let redundant = near
                        && self
                            .rec
                            .get(&t)
                            .is_some_and(|r| r.views.iter().any(|v| dist(*v, q) < self.spacing));
                    if redundant {
                        continue;
                    }
                    in_view += 1;
                    // The present level is the present ISC (the host's, else the
                    // surrogate's for a recorded triplet, else 0).
                    let level = self.level(&t);
                    if level < self.saturation {
                        open.push((level, t));
                    }
                }
            }
        }
        let cap = self.params.scored_triplets;
        if cap > 0 && open.len() > cap {
            // The `cap` least known (a total order: level, then key), then in key order.
            let by_level = |x: &(f64, Tri), y: &(f64, Tri)| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1));
            open.select_nth_unstable_by(cap - 1, by_level);
            open.truncate(cap);
        }
        let mut out: Vec<Tri> = open.into_iter().map(|(_, t)| t).collect();
        out.sort_unstable();
        (in_view, out)
    }

    /// Compute and cache, in parallel, the present surrogates of those of `tris` (sorted
    /// triplets) that a posterior will need and the cache lacks: the same values
    /// [`GainContext::posterior_idx`] would compute on first use, computed once each and
    /// without taking the cache's lock per triplet. O(U·S_o·S_i) for U new triplets.
    pub(super) fn prefill<'t>(&self, tris: impl Iterator<Item = &'t Tri>) {
        use rayon::prelude::*;
        let all: Vec<Tri> = tris.copied().collect();
        let mut need: Vec<Tri> = {
            let Ok(cache) = self.pre.read() else {
                return;
            };
            all.par_iter()
                .copied()
                .filter(|t| {
                    let host = self.rec.get(t).and_then(|r| r.isc);
                    !host.is_some_and(|h| h >= self.saturation) && !cache.contains_key(t)
                })
                .collect()
        };
        need.par_sort_unstable();
        need.dedup();
        if need.is_empty() {
            return;
        }
        let made: Vec<(Tri, Arc<PreSurrogate>)> = need
            .par_iter()
            .map(|&t| (t, Arc::new(self.compute_pre_surrogate(t))))
            .collect();
        if let Ok(mut cache) = self.pre.write() {
            cache.extend(made);
        }
    }

    /// Stage-A (present ISC, expected posterior ISC) of the triplets among `visible` (ids;
    /// unknown ids ignored) that a view from `q` can change ([`GainContext::visible_open`]),
    /// with the number of triplets in view. The kept ones come in key order.
    /// O(T_v·(V + log T_v) + M·S_o·S_i) for T_v triplets in view and M scored.
    pub(super) fn visible_posteriors(
        &self,
        q: [f64; 2],
        visible: &[u32],
    ) -> (usize, Vec<SeenTriplet>) {
        let (in_view, open) = self.visible_open(q, visible);
        (in_view, self.posteriors(q, &open))
    }

    /// The stage-A posteriors of the sorted triplets `open` for a view from `q`.
    /// O(M·S_o·S_i) for M triplets.
    fn posteriors(&self, q: [f64; 2], open: &[Tri]) -> Vec<SeenTriplet> {
        // One read of the cache for the whole list (after `prefill` every surrogate needed
        // is in it; one that is not is computed here, as `pre_surrogate` would).
        let cache = self.pre.read().ok();
        open.iter()
            .map(|&t| {
                let (present, post) = match cache.as_ref() {
                    Some(c) => self.posterior_with(t, q, |t| match c.get(&t) {
                        Some(p) => PreRef::Cached(p),
                        None => PreRef::Owned(self.compute_pre_surrogate(t)),
                    }),
                    None => self.posterior_idx(t, q),
                };
                SeenTriplet {
                    t,
                    ix: t,
                    present,
                    post,
                }
            })
            .collect()
    }

    /// Gain terms of a viewpoint `q` that sees `visible` (ids, ascending): the exploit term
    /// over the triplets among them and the one-step composed gain on unseen triplets
    /// (stage A, the surrogate); [`GainContext::gain_batch`] of one candidate.
    pub fn gain(&self, q: [f64; 2], visible: &[u32]) -> GainTerms {
        self.gain_batch(&[(q, visible)]).pop().unwrap_or_default()
    }

    /// Stage-A gain terms ([`GainContext::gain`]) of a batch of viewpoints, each given as
    /// its position and the landmark ids it would see: the posteriors of every candidate
    /// in parallel, then the open-target lists of the pairs they touch, then the composed
    /// gains in parallel; collected in order, so the result does not depend on the thread
    /// count. O(K·(T_v + M·S_o·S_i + M·o)) for K candidates, T_v triplets in view, M
    /// scored and o open targets per pair.
    pub fn gain_batch(&self, candidates: &[([f64; 2], &[u32])]) -> Vec<GainTerms> {
        use rayon::prelude::*;
        let views: Vec<(usize, Vec<Tri>)> = candidates
            .par_iter()
            .map(|(q, visible)| self.visible_open(*q, visible))
            .collect();
        self.prefill(views.iter().flat_map(|(_, open)| open.iter()));
        let stage_a: Vec<(GainTerms, Vec<(Tri, f64)>)> = candidates
            .par_iter()
            .zip(views)
            .map(|((q, _), (in_view, open))| {
                let seen = self.posteriors(*q, &open);
                let mut terms = GainTerms {
                    triplets_seen: in_view,
                    ..GainTerms::default()
                };
                let mut changed: Vec<(Tri, f64)> = Vec::new();
                for s in &seen {
                    terms.observed += (s.post - s.present).max(0.0);
                    if s.post > self.level(&s.t) + 1e-12 {
                        changed.push((s.t, s.post));
                    }
                }
                (terms, changed)
            })
            .collect();
        let open = self.open_lists(stage_a.iter().flat_map(|(_, c)| c.iter().map(|x| &x.0)));
        stage_a
            .into_par_iter()
            .map(|(mut terms, changed)| {
                terms.composed = self.composed_gain(changed, &open);
                terms
            })
            .collect()
    }

    /// Weighted increase of the composition levels of unseen triplets when the triplets in
    /// `changed` (sorted landmark indices, new level) rise: each changed triplet is a
    /// source with every known or changed triplet sharing one of its pairs (from the pair
    /// index). O(C·(m + C) + R·log R) for C changed triplets, m known triplets per pair
    /// and R raised targets.
    pub(super) fn composed_gain(&self, mut changed: Vec<(Tri, f64)>, open: &OpenLists) -> f64 {
        if self.params.composition_weight <= 0.0 || changed.is_empty() {
            return 0.0;
        }
        // The landmarks of the changed triplets, numbered 0..k: a triplet with a landmark
        // outside them is not changed, and one inside them is looked up in a k³ table by
        // its local numbers (a hash map when k is large), so the per-source and
        // per-target tests below hash nothing.
        const NONE: u32 = u32::MAX;
        let mut local = vec![NONE; self.ids.len()];
        let mut k = 0u32;
        for &(t, _) in &changed {
            for l in t {
                if let Some(x) = local.get_mut(l)
                    && *x == NONE
                {
                    *x = k;
                    k += 1;
                }
            }
        }
        let k = k as usize;
        let code = |t: &Tri| -> Option<usize> {
            let [a, b, c] = t.map(|l| local.get(l).copied().unwrap_or(NONE));
            (a != NONE && b != NONE && c != NONE)
                .then(|| (a as usize * k + b as usize) * k + c as usize)
        };
        let use_table = k <= 32;
        let mut table: Vec<f64> = if use_table {
            vec![f64::NAN; k * k * k]
        } else {
            Vec::new()
        };
        let mut changed_level: FxHashMap<Tri, f64> = FxHashMap::default();
        for &(t, l) in &changed {
            match (use_table, code(&t)) {
                (true, Some(c)) => table[c] = l,
                _ => {
                    changed_level.insert(t, l);
                }
            }
        }
        let changed_at = |t: &Tri| -> Option<f64> {
            let c = code(t)?;
            if use_table {
                let v = table[c];
                (!v.is_nan()).then_some(v)
            } else {
                changed_level.get(t).copied()
            }
        };
        let is_changed = |t: &Tri| changed_at(t).is_some();
        // The changed triplets that were not known, by pair (the known ones are in the
        // pair index already).
        let mut fresh: FxHashMap<[usize; 2], Vec<(usize, f64)>> = FxHashMap::default();
        for &(u, l) in &changed {
            if self.level(&u) <= 0.0 {
                for (p, third) in tri_pairs(u) {
                    fresh.entry(p).or_default().push((third, l));
                }
            }
        }
        let f = 1.0 - self.params.alpha * self.params.alpha;
        // The best new level of every raised target and its present composition level,
        // keyed by the packed target (`pack_tri`: the same order, cheaper to hash and sort).
        let mut raised: FxHashMap<u128, (f64, f64)> = FxHashMap::default();
        let mut raise = |target: Tri, v: f64, now: f64| {
            let e = raised.entry(pack_tri(target)).or_insert((v, now));
            if v > e.0 {
                e.0 = v;
            }
        };
        changed.sort_by_key(|c| c.0);
        for &(t, l1) in &changed {
            for ([b, w], a) in tri_pairs(t) {
                // Sources on the pair (b, w): the known ones (at their new level if they
                // changed), from the open-target lists (the others reach only known
                // targets, which gain nothing), and the changed ones that were not known.
                // b, w and a are landmarks of a changed triplet; a source {b, w, d} or a
                // target {a, b, d} / {a, w, d} can be changed only when d is one too.
                for o in open.get(&([b, w], a)) {
                    let d = o.d as usize;
                    let d_local = local.get(d).is_some_and(|&x| x != NONE);
                    let l2 = if d_local {
                        changed_at(&sort3(b, w, d)).unwrap_or(o.level)
                    } else {
                        o.level
                    };
                    let v = f * (l1 + l2) / 2.0;
                    for (x, now) in [b, w].into_iter().zip(o.now) {
                        // A known target has `now` = ∞ and is never raised.
                        if v > now {
                            let target = sort3(a, x, d);
                            if !(d_local && is_changed(&target)) {
                                raise(target, v, now);
                            }
                        }
                    }
                }
                let new = fresh.get(&[b, w]).map(Vec::as_slice).unwrap_or(&[]);
                if new.is_empty() {
                    continue;
                }
                // A target {a, x, d} is known exactly when d is a third of the pair (a, x).
                let on = [self.thirds(a, b), self.thirds(a, w)];
                for &(d, l_old) in new {
                    if d == a {
                        continue;
                    }
                    let l2 = changed_at(&sort3(b, w, d)).unwrap_or(l_old);
                    let v = f * (l1 + l2) / 2.0;
                    for (x, on_ax) in [b, w].into_iter().zip(on) {
                        let target = sort3(a, x, d);
                        if on_ax.binary_search_by_key(&d, |e| e.0).is_ok() || is_changed(&target) {
                            continue;
                        }
                        let now = self.composed.get(&target).copied().unwrap_or(0.0);
                        if v > now {
                            raise(target, v, now);
                        }
                    }
                }
            }
        }
        // Summed in target order, so that the result does not depend on the map's order.
        let mut raised: Vec<(u128, (f64, f64))> = raised.into_iter().collect();
        raised.sort_unstable_by_key(|x| x.0);
        let inc: f64 = raised.iter().map(|(_, (v, now))| v - now).sum();
        self.params.composition_weight * inc
    }
}

/// Three indices packed into one integer, 42 bits each, so that the integers order as
/// the triples do (lexicographically) for indices below 2⁴².
fn pack_tri(t: Tri) -> u128 {
    ((t[0] as u128) << 84) | ((t[1] as u128) << 42) | t[2] as u128
}

/// The (pair, third) key of [`pack_tri`]`([b, w, a])`.
fn unpack_pair_third(k: u128) -> PairThird {
    let m = (1u128 << 42) - 1;
    (
        [(k >> 84) as usize, ((k >> 42) & m) as usize],
        (k & m) as usize,
    )
}

/// One triplet in view of a candidate, with its stage-A posterior.
#[derive(Debug, Clone, Copy)]
pub(super) struct SeenTriplet {
    /// The sorted landmark indices.
    pub(super) t: Tri,
    /// Landmark indices.
    pub(super) ix: [usize; 3],
    /// Present ISC.
    pub(super) present: f64,
    /// Stage-A expected posterior ISC.
    pub(super) post: f64,
}

/// A landmark pair (b, w) and the third landmark a of a triplet on it.
type PairThird = ([usize; 2], usize);

/// The open-target lists of a batch ([`GainContext::open_lists`]): the sources of every
/// (pair, third) key, one run of a flat array each, found by the packed key
/// ([`pack_tri`] of `[b, w, a]`).
pub(super) struct OpenLists {
    index: FxHashMap<u128, (u32, u32)>,
    sources: Vec<OpenSource>,
}

impl OpenLists {
    /// The open sources of the pair (b, w) for the third landmark a (empty when there
    /// are none). O(1) expected.
    pub(super) fn get(&self, key: &PairThird) -> &[OpenSource] {
        let ([b, w], a) = *key;
        match self.index.get(&pack_tri([b, w, a])) {
            Some(&(at, len)) => &self.sources[at as usize..(at + len) as usize],
            None => &[],
        }
    }
}

/// A known source {b, w, d} of an open composition target (see
/// [`GainContext::open_lists`]): the third landmark d, the present level of {b, w, d},
/// and the present composition levels of the targets {a, b, d} and {a, w, d}, ∞ for a
/// known target (which gains nothing).
#[derive(Debug, Clone, Copy)]
pub(super) struct OpenSource {
    d: u32,
    level: f64,
    now: [f64; 2],
}

/// A present surrogate borrowed from the cache or computed for one use.
enum PreRef<'p> {
    Cached(&'p Arc<PreSurrogate>),
    Owned(PreSurrogate),
}

impl std::ops::Deref for PreRef<'_> {
    type Target = PreSurrogate;
    fn deref(&self) -> &PreSurrogate {
        match self {
            PreRef::Cached(p) => p,
            PreRef::Owned(p) => p,
        }
    }
}

/// The cached present surrogate of one triplet: its ISC, and per outer draw the three
/// landmarks' information sums (prior + recorded views).
struct PreSurrogate {
    isc: f64,
    info: Vec<[([f64; 3], usize); 3]>,
}
