//! Stage A's view-geometry surrogate of the single-triplet estimator: bearing-only Fisher
//! information of each landmark, the EDC state histogram of draws from the resulting
//! Gaussians, and the expected posterior over draws from the belief.

use super::params::GainParams;
use super::record::{TripletKey, TripletRecord};
use crate::belief::Belief;
use crate::error::PlannerError;
use qmap::dist::max_entropy;
use qmap::edc::NUM_STATES;
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use std::collections::BTreeMap;

/// Precomputed standard-normal draws shared by all candidates (common random numbers make
/// candidate comparisons low-variance and deterministic).
#[derive(Debug, Clone)]
pub struct NoiseBank {
    pub(super) outer: Vec<[f64; 6]>,
    pub(super) inner: Vec<[f64; 6]>,
    /// `−p ln p` for `p = k/t`, at `t·(S_i + 1) + k` (0 < k ≤ t ≤ S_i inner draws): a
    /// histogram's entropy is a sum of table entries, the same values as computed.
    plogp: Vec<f64>,
    /// ln 20, the entropy of the uniform distribution over the states.
    max_entropy: f64,
}

impl NoiseBank {
    /// Draw the bank from `params.seed`.
    pub fn new(params: &GainParams) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
        let mut draw = |n: usize| -> Vec<[f64; 6]> {
            (0..n)
                .map(|_| {
                    let mut v = [0.0; 6];
                    for x in &mut v {
                        *x = StandardNormal.sample(&mut rng);
                    }
                    v
                })
                .collect()
        };
        let outer = draw(params.outer_samples.max(1));
        let inner = draw(params.inner_samples.max(1));
        let n = inner.len();
        let mut plogp = vec![0.0; (n + 1) * (n + 1)];
        for t in 1..=n {
            for k in 1..=t {
                let p = k as f64 / t as f64;
                plogp[t * (n + 1) + k] = -p * p.ln();
            }
        }
        NoiseBank {
            outer,
            inner,
            plogp,
            max_entropy: max_entropy(),
        }
    }
}

/// Mean and 2×2 Cholesky factor (lower, row-major [l00, l10, l11]) of a landmark.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LandmarkGauss {
    /// Mean position.
    pub mean: [f64; 2],
    /// Lower Cholesky factor entries [l00, l10, l11].
    pub chol: [f64; 3],
}

impl LandmarkGauss {
    /// From a mean and covariance (regularised if not positive definite).
    pub fn new(mean: [f64; 2], cov: [[f64; 2]; 2]) -> Self {
        LandmarkGauss {
            mean,
            chol: chol2(cov),
        }
    }

    /// A draw from the Gaussian given two standard-normal numbers.
    pub fn sample(&self, z0: f64, z1: f64) -> [f64; 2] {
        [
            self.mean[0] + self.chol[0] * z0,
            self.mean[1] + self.chol[1] * z0 + self.chol[2] * z1,
        ]
    }
}

fn chol2(c: [[f64; 2]; 2]) -> [f64; 3] {
    let a = c[0][0].max(1e-12);
    let l00 = a.sqrt();
    let l10 = c[1][0] / l00;
    let l11 = (c[1][1] - l10 * l10).max(1e-12).sqrt();
    [l00, l10, l11]
}

/// Landmark means and covariances from the belief, by id.
pub fn belief_landmarks(belief: &Belief) -> BTreeMap<u32, LandmarkGauss> {
    belief
        .landmark_ids()
        .into_iter()
        .filter_map(|id| {
            let (m, c) = belief.landmark(id)?;
            Some((
                id,
                LandmarkGauss::new(m, [[c[(0, 0)], c[(0, 1)]], [c[(1, 0)], c[(1, 1)]]]),
            ))
        })
        .collect()
}

/// Bearing-only Fisher information of one landmark at `l`: the prior plus every view,
/// as `([m₀₀, m₀₁, m₁₁], views)`. O(V).
pub(super) fn view_information(
    l: [f64; 2],
    views: &[[f64; 2]],
    p: &GainParams,
) -> ([f64; 3], usize) {
    let lp = 1.0 / (p.prior_sigma * p.prior_sigma);
    let mut m = ([lp, 0.0, lp], 0);
    for v in views {
        add_view_information(&mut m, l, *v, p);
    }
    m
}

/// Add the information of one view from `v` of the landmark at `l`. O(1).
pub(super) fn add_view_information(
    m: &mut ([f64; 3], usize),
    l: [f64; 2],
    v: [f64; 2],
    p: &GainParams,
) {
    let az = p.azimuth_noise_deg.to_radians();
    let s2 = az * az;
    let dx = l[0] - v[0];
    let dy = l[1] - v[1];
    let r2 = (dx * dx + dy * dy).max(1e-6);
    // n = (−dy, dx)/r ; n nᵀ / (σ² r²) = [dy², −dxdy; −dxdy, dx²] / (σ² r⁴)
    let w = 1.0 / (s2 * r2 * r2);
    m.0[0] += dy * dy * w;
    m.0[1] -= dx * dy * w;
    m.0[2] += dx * dx * w;
    m.1 += 1;
}

/// The position covariance of an information sum, inflated while fewer than three views
/// exist. O(1).
fn information_covariance(m: ([f64; 3], usize), p: &GainParams) -> [[f64; 2]; 2] {
    let [m00, m01, m11] = m.0;
    let det = (m00 * m11 - m01 * m01).max(1e-300);
    let mut c = [[m11 / det, -m01 / det], [-m01 / det, m00 / det]];
    let infl = match m.1 {
        0 | 1 => p.few_view_inflation[0],
        2 => p.few_view_inflation[1],
        _ => 1.0,
    };
    for row in &mut c {
        for x in row.iter_mut() {
            *x *= infl;
        }
    }
    c
}

/// Surrogate ISC of a triplet at landmark positions `pos` with views (+ `extra`). O(V + S_i).
fn surrogate_isc(
    pos: [[f64; 2]; 3],
    views: &[[f64; 2]],
    extra: Option<[f64; 2]>,
    p: &GainParams,
    bank: &NoiseBank,
) -> f64 {
    let info = pos.map(|l| {
        let mut m = view_information(l, views, p);
        if let Some(v) = extra {
            add_view_information(&mut m, l, v, p);
        }
        m
    });
    surrogate_from_information(pos, info, p, bank)
}

/// Surrogate ISC of a triplet at landmark positions `pos` from the three landmarks'
/// information sums: the state histogram of the inner draws. O(S_i).
pub(super) fn surrogate_from_information(
    pos: [[f64; 2]; 3],
    info: [([f64; 3], usize); 3],
    p: &GainParams,
    bank: &NoiseBank,
) -> f64 {
    if info[0].1 == 0 {
        return 0.0;
    }
    let g: [LandmarkGauss; 3] =
        [0, 1, 2].map(|j| LandmarkGauss::new(pos[j], information_covariance(info[j], p)));
    let mut hist = [0u32; NUM_STATES];
    let mut total = 0u32;
    for z in &bank.inner {
        let a = g[0].sample(z[0], z[1]);
        let b = g[1].sample(z[2], z[3]);
        let c = g[2].sample(z[4], z[5]);
        if let Some(s) = fast_state(a, b, c) {
            hist[s] += 1;
            total += 1;
        }
    }
    if total == 0 {
        return 0.0;
    }
    let row = total as usize * (bank.inner.len() + 1);
    let h: f64 = hist
        .iter()
        .filter(|&&k| k > 0)
        .map(|&k| bank.plogp[row + k as usize])
        .sum();
    (1.0 - h / bank.max_entropy).clamp(0.0, 1.0)
}

/// EDC state index (0-based) of C in the AB frame, computing the frame coordinates
/// directly (A = (0,0), B = (0,1), left of A→B is x < 0) and classifying them with
/// [`qmap::edc::classify_frame`]. `None` when A and B coincide. O(1).
pub fn fast_state(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> Option<usize> {
    let v = [b[0] - a[0], b[1] - a[1]];
    let l2 = v[0] * v[0] + v[1] * v[1];
    if l2.is_nan() || l2 <= 1e-18 {
        return None;
    }
    let u = [c[0] - a[0], c[1] - a[1]];
    let y = (u[0] * v[0] + u[1] * v[1]) / l2;
    let x = (u[0] * v[1] - u[1] * v[0]) / l2;
    Some(qmap::edc::classify_frame(x, y).index())
}

/// Expected posterior of one triplet if a view is taken from `q`: returns
/// (present ISC, expected posterior ISC). O(S_o·S_i).
pub fn expected_triplet_posterior(
    key: &TripletKey,
    record: Option<&TripletRecord>,
    landmarks: &BTreeMap<u32, LandmarkGauss>,
    q: [f64; 2],
    p: &GainParams,
    bank: &NoiseBank,
) -> Result<(f64, f64), PlannerError> {
    let lm = |id: u32| {
        landmarks
            .get(&id)
            .copied()
            .ok_or(PlannerError::UnknownLandmark(id))
    };
    let g = [lm(key[0])?, lm(key[1])?, lm(key[2])?];
    let empty: Vec<[f64; 2]> = Vec::new();
    let views = record.map(|r| &r.views).unwrap_or(&empty);
    let mut pre = 0.0;
    let mut post = 0.0;
    for z in &bank.outer {
        let pos = [
            g[0].sample(z[0], z[1]),
            g[1].sample(z[2], z[3]),
            g[2].sample(z[4], z[5]),
        ];
        pre += surrogate_isc(pos, views, None, p, bank);
        post += surrogate_isc(pos, views, Some(q), p, bank);
    }
    let n = bank.outer.len() as f64;
    let (s_pre, s_post) = (pre / n, (post / n).max(pre / n));
    let present = record.and_then(|r| r.isc).unwrap_or(s_pre);
    let resid = if s_pre < 1.0 - 1e-9 {
        ((1.0 - s_post) / (1.0 - s_pre)).clamp(0.0, 1.0)
    } else {
        1.0
    };
    Ok((present, 1.0 - (1.0 - present) * resid))
}
