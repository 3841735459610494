//! Stage B of the two-stage scorer: the fast single-triplet estimator fed the recorded
//! views and the candidate's simulated view.

use super::composition::{Tri, sort3};
use super::context::{GainContext, SeenTriplet};
use super::record::TripletKey;
use super::surrogate::LandmarkGauss;
use super::terms::{GainStage, GainTerms};
use crate::error::PlannerError;
use qmap::estimate::{Method, Noise, TripletEstimator, mix_seed, simulate_views};
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;
use rand_distr::StandardNormal;

impl GainContext<'_> {
    /// Stage B for one triplet seen from camera pose `q` = [x, y, θ]: (present ISC,
    /// expected posterior ISC under the fast single-triplet estimator, views the estimator
    /// rejected summed over the draws). For each of `rescore_samples` draws of (A, B, C)
    /// from the belief: the recorded views (at most `rescore_max_views`) and then `q` are
    /// simulated with [`simulate_views`] (bearing noise `azimuth_noise_deg`; heading of each
    /// move with noise `heading_noise_deg`), and fed to the estimator as a host map does (a
    /// rejected view is skipped, so a view from `q` that the estimator rejects is worth
    /// nothing in that draw); the ISC after the last view is averaged over the draws. Present ISC = the host's, else the estimator's mean ISC after the recorded
    /// views, else 0 (no view). The draws, the simulated noise and the estimator seed
    /// depend only on the decision seed and the triplet (common random numbers across
    /// candidates). O(S·V) estimator steps.
    pub fn estimator_posterior(
        &self,
        key: &TripletKey,
        q: [f64; 3],
    ) -> Result<(f64, f64, usize), PlannerError> {
        Ok(self.estimator_idx(self.key_index(key)?, q))
    }

    fn estimator_idx(&self, ix: [usize; 3], q: [f64; 3]) -> (f64, f64, usize) {
        self.extend_prefixes(&self.prefixes(ix), q)
    }

    /// The candidate-independent part of stage B for one triplet: for each draw, the
    /// landmarks drawn from the belief and the estimator fed the (thinned) recorded views,
    /// and the seed of the candidate view's noise. Views the estimator rejects are skipped, as a
    /// host map skips them. O(S·V) estimator steps.
    fn prefixes(&self, ix: [usize; 3]) -> TripletPrefix {
        use rand_distr::Distribution as _;
        let p = self.params;
        let t = sort3(ix[0], ix[1], ix[2]);
        let rec = self.rec.get(&t).copied();
        let all: &[[f64; 2]] = rec.map(|r| r.views.as_slice()).unwrap_or(&[]);
        let views = thin_views(all, p.rescore_max_views.max(1));
        let noise = self.noise();
        let key = [self.ids[ix[0]], self.ids[ix[1]], self.ids[ix[2]]];
        let base = key.iter().fold(mix_seed(p.seed, 0x00B5_7A6E), |h, &id| {
            mix_seed(h, id as u64)
        });
        let draws = (0..p.rescore_samples.max(1))
            .map(|s| {
                let seed = mix_seed(base, s as u64);
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                let mut draw = |gs: &LandmarkGauss| {
                    let z0: f64 = StandardNormal.sample(&mut rng);
                    let z1: f64 = StandardNormal.sample(&mut rng);
                    gs.sample(z0, z1)
                };
                let lm = [
                    draw(&self.gauss[ix[0]]),
                    draw(&self.gauss[ix[1]]),
                    draw(&self.gauss[ix[2]]),
                ];
                let centre = [
                    (lm[0][0] + lm[1][0] + lm[2][0]) / 3.0,
                    (lm[0][1] + lm[1][1] + lm[2][1]) / 3.0,
                ];
                // Recorded views keep positions only; the estimator's measurements are all
                // relative to the camera axis, so its direction is a gauge: face the triplet.
                let mut d = DrawPrefix {
                    lm,
                    est: TripletEstimator::new(Method::Fast, noise, p.estimator, mix_seed(seed, 1))
                        .ok(),
                    last: None,
                    failed: 0,
                    seed: mix_seed(seed, 2),
                };
                for v in &views {
                    let pose = [v[0], v[1], (centre[1] - v[1]).atan2(centre[0] - v[0])];
                    if !d.feed(pose, noise, &mut rng) {
                        d.failed += 1;
                    }
                }
                d
            })
            .collect();
        TripletPrefix {
            host: rec.and_then(|r| r.isc),
            draws,
        }
    }

    /// Extend each draw's prefix by the view from `q`: (present ISC, mean ISC after the
    /// view, rejected views). O(S) estimator steps (plus a clone of each prefix).
    fn extend_prefixes(&self, pre: &TripletPrefix, q: [f64; 3]) -> (f64, f64, usize) {
        let noise = self.noise();
        let (mut before, mut after, mut failed) = (0.0, 0.0, 0usize);
        for d in &pre.draws {
            let b0 = d.isc();
            let mut e = d.clone();
            let mut rng = ChaCha8Rng::seed_from_u64(d.seed);
            let accepted = e.feed(q, noise, &mut rng);
            before += b0;
            after += if accepted { e.isc() } else { b0 };
            failed += d.failed + usize::from(!accepted);
        }
        let k = pre.draws.len().max(1) as f64;
        (pre.host.unwrap_or(before / k), after / k, failed)
    }

    fn noise(&self) -> Noise {
        Noise {
            azimuth: self.params.azimuth_noise_deg.to_radians(),
            heading: self.params.heading_noise_deg.to_radians(),
        }
    }

    /// Stage B of the two-stage scorer for a batch of candidates, each given as its camera
    /// pose [x, y, θ] and the landmark ids it would see. For every candidate, up to
    /// `rescore_triplets` of the triplets it sees (least known first: lowest present
    /// level, then key; saturated ones skipped) get their expected posterior from
    /// [`GainContext::estimator_posterior`]; the rest keep the stage-A posterior. Observed
    /// gain = Σ max(0, posterior − present); the composed gain is recomputed from the
    /// stage-B posteriors. The recorded views of each distinct triplet are fed to the
    /// estimators once (they do not depend on the candidate); then all (candidate, triplet)
    /// jobs add their view in parallel (rayon) and are collected in order, so the result is
    /// deterministic. O(U·S·V + K·M·S) estimator steps for U distinct triplets.
    pub fn rescore(&self, candidates: &[([f64; 3], &[u32])]) -> Vec<GainTerms> {
        use rayon::prelude::*;
        let seen: Vec<(usize, Vec<SeenTriplet>)> = candidates
            .par_iter()
            .map(|(q, vis)| self.visible_posteriors([q[0], q[1]], vis))
            .collect();
        let mut jobs: Vec<(usize, usize)> = Vec::new();
        for (ci, (_, st)) in seen.iter().enumerate() {
            let mut order: Vec<usize> = (0..st.len())
                .filter(|&k| st[k].present < self.saturation)
                .collect();
            order.sort_by(|&x, &y| {
                self.level(&st[x].t)
                    .total_cmp(&self.level(&st[y].t))
                    .then(st[x].t.cmp(&st[y].t))
            });
            order.truncate(self.params.rescore_triplets);
            jobs.extend(order.into_iter().map(|k| (ci, k)));
        }
        // The recorded-view part is candidate-independent (common random numbers): feed it
        // once per triplet, then extend a copy by each candidate's view.
        let mut uniq: Vec<(Tri, [usize; 3])> = jobs
            .iter()
            .map(|&(ci, k)| (seen[ci].1[k].t, seen[ci].1[k].ix))
            .collect();
        uniq.sort_unstable_by_key(|u| u.0);
        uniq.dedup_by_key(|u| u.0);
        let prefixes: Vec<TripletPrefix> = uniq.par_iter().map(|u| self.prefixes(u.1)).collect();
        let results: Vec<(f64, f64, usize)> = jobs
            .par_iter()
            .map(|&(ci, k)| {
                let t = seen[ci].1[k].t;
                let at = uniq.partition_point(|u| u.0 < t);
                self.extend_prefixes(&prefixes[at], candidates[ci].0)
            })
            .collect();
        let mut stage_b: Vec<Vec<Option<(f64, f64, usize)>>> =
            seen.iter().map(|st| vec![None; st.1.len()]).collect();
        for (&(ci, k), r) in jobs.iter().zip(results) {
            stage_b[ci][k] = Some(r);
        }
        let partial: Vec<(GainTerms, Vec<(Tri, f64)>)> = seen
            .iter()
            .enumerate()
            .map(|(ci, (in_view, st))| {
                let mut terms = GainTerms {
                    triplets_seen: *in_view,
                    stage: GainStage::Estimator,
                    ..GainTerms::default()
                };
                let mut changed: Vec<(Tri, f64)> = Vec::new();
                for (k, s) in st.iter().enumerate() {
                    let (present, post) = match stage_b[ci][k] {
                        Some((pr, po, f)) => {
                            terms.triplets_estimated += 1;
                            terms.estimator_failures += f;
                            (pr, po)
                        }
                        None => (s.present, s.post),
                    };
                    terms.observed += (post - present).max(0.0);
                    if post > self.level(&s.t) + 1e-12 {
                        changed.push((s.t, post));
                    }
                }
                (terms, changed)
            })
            .collect();
        let open = self.open_lists(partial.iter().flat_map(|(_, c)| c.iter().map(|x| &x.0)));
        partial
            .into_par_iter()
            .map(|(mut terms, changed)| {
                terms.composed = self.composed_gain(changed, &open);
                terms
            })
            .collect()
    }
}

/// Stage-B state of one triplet before the candidate's view: one prefix per draw.
#[derive(Clone)]
struct TripletPrefix {
    /// Host-supplied present ISC.
    host: Option<f64>,
    /// Per draw.
    draws: Vec<DrawPrefix>,
}

/// One draw of stage B: landmarks, the estimator after the accepted recorded views, the
/// last accepted camera pose, rejected views and the seed of the candidate view's noise.
#[derive(Clone)]
struct DrawPrefix {
    lm: [[f64; 2]; 3],
    est: Option<TripletEstimator>,
    last: Option<[f64; 3]>,
    failed: usize,
    /// Seed of the candidate view's noise (the same for every candidate).
    seed: u64,
}

impl DrawPrefix {
    /// ISC of the estimate so far (0 before any accepted view).
    fn isc(&self) -> f64 {
        match (&self.est, self.last) {
            (Some(e), Some(_)) => e.distribution().isc(),
            _ => 0.0,
        }
    }

    /// Simulate the view from `pose` (and the heading of the move from the last accepted
    /// pose) and feed it; a rejected view leaves the estimator unchanged. Returns whether
    /// it was accepted. One estimator step.
    fn feed(&mut self, pose: [f64; 3], noise: Noise, rng: &mut ChaCha8Rng) -> bool {
        use rand_distr::Distribution as _;
        let Some(est) = &self.est else {
            return false;
        };
        let view = simulate_views(
            self.lm[0],
            self.lm[1],
            self.lm[2],
            &[pose],
            noise,
            &mut *rng,
        )
        .ok()
        .and_then(|v| v.first().copied());
        let nz: f64 = StandardNormal.sample(&mut *rng);
        let Some(view) = view else {
            return false;
        };
        let mut trial = est.clone();
        if let Some(lp) = self.last {
            let h = (pose[1] - lp[1]).atan2(pose[0] - lp[0]) - lp[2] + noise.heading * nz;
            if trial
                .set_last_heading(qmap::estimate::wrap_angle(h))
                .is_err()
            {
                return false;
            }
        }
        if trial.add_view(view).is_err() {
            return false;
        }
        self.est = Some(trial);
        self.last = Some(pose);
        true
    }
}

/// At most `max` of `views`, evenly spaced, first and last kept, order preserved. O(max).
pub(super) fn thin_views(views: &[[f64; 2]], max: usize) -> Vec<[f64; 2]> {
    if views.len() <= max {
        return views.to_vec();
    }
    if max == 1 {
        return vec![views[views.len() - 1]];
    }
    let last = (views.len() - 1) as f64;
    (0..max)
        .map(|i| views[((i as f64) * last / (max - 1) as f64).round() as usize])
        .collect()
}
