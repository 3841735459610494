//! Geometry of the EDC states inside the box x∈[−2,2], y∈[−2,3] of the AB frame:
//! areas, centroids, and uniform sampling in a state's region.
//!
//! Areas and centroids are integrated once (lazily) and exactly in x: at each height y
//! a state's cross-section is a union of x-intervals bounded by the box, the line x = 0
//! and the two unit circles around A and B, so ∫dx and ∫x dx are closed-form. The
//! y-integral uses composite Gauss–Legendre quadrature on every band between the
//! breakpoints y ∈ {−2, −1, 0, 0.5, 1, 2, 3}, with the smoothstep substitution
//! y = a + (b−a)(3s² − 2s³) that removes the square-root singularities where a circle
//! meets a band edge; the result is accurate to about 1e-12.

use crate::edc::{NUM_STATES, State, classify_frame};
use rand::{Rng, RngExt};
use std::sync::OnceLock;

/// The box x∈[−2,2], y∈[−2,3] (in baselines) used for state geometry and composition,
/// as `[xmin, xmax, ymin, ymax]`.
pub const BOX: [f64; 4] = [-2.0, 2.0, -2.0, 3.0];

/// Area and centroid of one state inside [`BOX`].
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct StateGeometry {
    /// Area in squared baselines.
    pub area: f64,
    /// Centroid `[x, y]` in the AB frame.
    pub centroid: [f64; 2],
}

fn half_width(r2: f64) -> Option<f64> {
    if r2 > 0.0 { Some(r2.sqrt()) } else { None }
}

/// Per-state (length, first moment ∫x dx) of the cross-section at height y.
fn cross_section(y: f64, out: &mut [[f64; 2]; NUM_STATES]) {
    let mut cuts: [f64; 7] = [BOX[0], 0.0, BOX[1], 0.0, 0.0, 0.0, 0.0];
    let mut n = 3;
    for w in [
        half_width(1.0 - y * y),
        half_width(1.0 - (y - 1.0) * (y - 1.0)),
    ]
    .into_iter()
    .flatten()
    {
        cuts[n] = -w;
        cuts[n + 1] = w;
        n += 2;
    }
    let cuts = &mut cuts[..n];
    cuts.sort_by(f64::total_cmp);
    for w in cuts.windows(2) {
        let (x0, x1) = (w[0], w[1]);
        if x1 <= x0 {
            continue;
        }
        let s = classify_frame(0.5 * (x0 + x1), y);
        out[s.index()][0] += x1 - x0;
        out[s.index()][1] += 0.5 * (x1 * x1 - x0 * x0);
    }
}

fn integrate() -> [StateGeometry; NUM_STATES] {
    // 8-point Gauss–Legendre nodes/weights on [-1, 1].
    const GL: [(f64, f64); 8] = [
        (-0.960_289_856_497_536_3, 0.101_228_536_290_376_26),
        (-0.796_666_477_413_626_7, 0.222_381_034_453_374_47),
        (-0.525_532_409_916_329, 0.313_706_645_877_887_3),
        (-0.183_434_642_495_649_8, 0.362_683_783_378_362),
        (0.183_434_642_495_649_8, 0.362_683_783_378_362),
        (0.525_532_409_916_329, 0.313_706_645_877_887_3),
        (0.796_666_477_413_626_7, 0.222_381_034_453_374_47),
        (0.960_289_856_497_536_3, 0.101_228_536_290_376_26),
    ];
    const BREAKS: [f64; 7] = [-2.0, -1.0, 0.0, 0.5, 1.0, 2.0, 3.0];
    const PIECES: usize = 64;
    let mut area = [0.0; NUM_STATES];
    let mut mx = [0.0; NUM_STATES];
    let mut my = [0.0; NUM_STATES];
    let mut cs = [[0.0; 2]; NUM_STATES];
    for band in BREAKS.windows(2) {
        let (a, b) = (band[0], band[1]);
        for k in 0..PIECES {
            let s0 = k as f64 / PIECES as f64;
            let s1 = (k + 1) as f64 / PIECES as f64;
            for &(xi, wi) in &GL {
                let s = 0.5 * (s0 + s1) + 0.5 * (s1 - s0) * xi;
                let ws = 0.5 * (s1 - s0) * wi;
                let y = a + (b - a) * (3.0 * s * s - 2.0 * s * s * s);
                let dy = (b - a) * 6.0 * s * (1.0 - s) * ws;
                cs.iter_mut().for_each(|c| *c = [0.0; 2]);
                cross_section(y, &mut cs);
                for i in 0..NUM_STATES {
                    area[i] += cs[i][0] * dy;
                    mx[i] += cs[i][1] * dy;
                    my[i] += cs[i][0] * y * dy;
                }
            }
        }
    }
    std::array::from_fn(|i| StateGeometry {
        area: area[i],
        centroid: [mx[i] / area[i], my[i] / area[i]],
    })
}

/// Area and centroid of every state inside [`BOX`] (index 0 = state 1). Computed once,
/// O(1) afterwards.
pub fn state_geometry() -> &'static [StateGeometry; NUM_STATES] {
    static GEOM: OnceLock<[StateGeometry; NUM_STATES]> = OnceLock::new();
    GEOM.get_or_init(integrate)
}

/// Area of state `s` inside [`BOX`] (squared baselines).
pub fn area(s: State) -> f64 {
    state_geometry()[s.index()].area
}

/// Centroid of state `s` inside [`BOX`].
pub fn centroid(s: State) -> [f64; 2] {
    state_geometry()[s.index()].centroid
}

/// Bounding box `[xmin, xmax, ymin, ymax]` of each left state inside [`BOX`]
/// (right states by mirroring). Exact: every state region lies inside its box.
fn left_bbox(k: u8) -> [f64; 4] {
    let r75 = 0.75_f64.sqrt();
    match k {
        1 => [-2.0, 0.0, 1.0, 3.0],
        3 => [-1.0, 0.0, 1.0, 2.0],
        5 => [-2.0, -r75, 0.5, 1.0],
        6 => [-1.0, 0.0, 0.5, 1.0],
        7 => [-r75, 0.0, 0.5, 1.0],
        11 => [-2.0, -r75, 0.0, 0.5],
        12 => [-1.0, 0.0, 0.0, 0.5],
        13 => [-r75, 0.0, 0.0, 0.5],
        17 => [-1.0, 0.0, -1.0, 0.0],
        _ => [-2.0, 0.0, -2.0, 0.0], // 19
    }
}

/// Bounding box `[xmin, xmax, ymin, ymax]` of state `s` inside [`BOX`].
pub fn state_bbox(s: State) -> [f64; 4] {
    if s.is_left() {
        left_bbox(s.number())
    } else {
        let b = left_bbox(s.mirror().number());
        [-b[1], -b[0], b[2], b[3]]
    }
}

/// Draw a point uniformly from the region of state `s` inside [`BOX`] (AB frame).
///
/// Rejection sampling from the state's own bounding box: acceptance is between 34 %
/// (states 6, 9, 12, 15) and 80 %, so the expected cost is O(1) — a few tens of
/// nanoseconds. Every state has positive area, so the loop terminates with probability 1.
pub fn sample_in_state<R: Rng + ?Sized>(s: State, rng: &mut R) -> [f64; 2] {
    let [x0, x1, y0, y1] = state_bbox(s);
    loop {
        let x = x0 + (x1 - x0) * rng.random::<f64>();
        let y = y0 + (y1 - y0) * rng.random::<f64>();
        if classify_frame(x, y) == s {
            return [x, y];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand::rngs::ChaCha8Rng;

    #[test]
    fn areas_and_centroids_match_test_vectors() {
        let st = |k| State::new(k).unwrap();
        let total: f64 = State::all().map(area).sum();
        assert!((total - 20.0).abs() < 1e-9, "total {total}");
        for k in [3, 4, 17, 18] {
            assert!((area(st(k)) - std::f64::consts::FRAC_PI_4).abs() < 1e-9);
        }
        let areas = [(1, 3.2146), (5, 0.5217), (6, 0.1712), (7, 0.3071)];
        for (k, a) in areas {
            assert!((area(st(k)) - a).abs() < 1e-3, "state {k}: {}", area(st(k)));
            assert!((area(st(k)) - area(st(k).mirror())).abs() < 1e-9);
        }
        let cents = [
            (1, [-1.141, 2.141]),
            (3, [-0.424, 1.424]),
            (5, [-1.478, 0.745]),
            (6, [-0.730, 0.847]),
            (7, [-0.339, 0.705]),
            (11, [-1.478, 0.255]),
            (12, [-0.730, 0.153]),
            (13, [-0.339, 0.295]),
            (17, [-0.424, -0.424]),
            (19, [-1.141, -1.141]),
        ];
        for (k, c) in cents {
            let g = centroid(st(k));
            assert!(
                (g[0] - c[0]).abs() < 1e-3 && (g[1] - c[1]).abs() < 1e-3,
                "state {k}: {g:?}"
            );
            let m = centroid(st(k).mirror());
            assert!((m[0] + g[0]).abs() < 1e-9 && (m[1] - g[1]).abs() < 1e-9);
        }
    }

    #[test]
    fn samples_stay_in_state_and_box() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for s in State::all() {
            let mut mean = [0.0; 2];
            let n = 4000;
            for _ in 0..n {
                let p = sample_in_state(s, &mut rng);
                assert_eq!(classify_frame(p[0], p[1]), s);
                assert!(p[0] >= BOX[0] && p[0] <= BOX[1] && p[1] >= BOX[2] && p[1] <= BOX[3]);
                mean[0] += p[0] / n as f64;
                mean[1] += p[1] / n as f64;
            }
            let c = centroid(s);
            assert!(
                (mean[0] - c[0]).abs() < 0.05 && (mean[1] - c[1]).abs() < 0.05,
                "{s}"
            );
        }
    }
}
