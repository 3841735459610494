//! Path shortcutting: every change passes the exact motion test, so a shortened path
//! never cuts a corner. Greedy line-of-sight skipping, random partial shortcuts between
//! points on two different segments, and corner pulling (replacing a vertex `v` between
//! `u` and `w` by `v + t(u − v)`, `v + t(w − v)` for the largest collision-free `t`,
//! found by bisection), repeated until the length stops improving.

use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};

use super::PrmParams;
use crate::collision::{Point, ValidityChecker};
use crate::path::polyline_length;

/// Greedy line-of-sight pass: from each kept point jump to the farthest later point it
/// sees. `O(n²)` motion checks worst case.
fn line_of_sight<C: ValidityChecker + ?Sized>(pts: &[Point], checker: &C) -> Vec<Point> {
    if pts.len() <= 2 {
        return pts.to_vec();
    }
    let mut out = vec![pts[0]];
    let mut i = 0;
    while i < pts.len() - 1 {
        let mut j = pts.len() - 1;
        while j > i + 1 && !checker.motion_valid(pts[i], pts[j]) {
            j -= 1;
        }
        out.push(pts[j]);
        i = j;
    }
    out
}

fn point_at(pts: &[Point], cum: &[f64], s: f64) -> (usize, Point) {
    let i = cum
        .partition_point(|&c| c <= s)
        .saturating_sub(1)
        .min(pts.len() - 2);
    let seg = cum[i + 1] - cum[i];
    let t = if seg > 0.0 {
        ((s - cum[i]) / seg).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (i, pts[i] + (pts[i + 1] - pts[i]) * t)
}

/// Random partial shortcuts: join two random points on different segments when the
/// straight motion between them is free.
fn partial_shortcuts<C: ValidityChecker + ?Sized>(
    mut pts: Vec<Point>,
    checker: &C,
    rng: &mut ChaCha8Rng,
    attempts: usize,
) -> Vec<Point> {
    for _ in 0..attempts {
        if pts.len() < 3 {
            break;
        }
        let mut cum = Vec::with_capacity(pts.len());
        let mut acc = 0.0;
        cum.push(0.0);
        for w in pts.windows(2) {
            acc += (w[1] - w[0]).norm();
            cum.push(acc);
        }
        if acc <= 0.0 {
            break;
        }
        let (mut s1, mut s2) = (rng.random_range(0.0..acc), rng.random_range(0.0..acc));
        if s1 > s2 {
            std::mem::swap(&mut s1, &mut s2);
        }
        let (i1, q1) = point_at(&pts, &cum, s1);
        let (i2, q2) = point_at(&pts, &cum, s2);
        if i1 == i2 {
            continue;
        }
        let old = (q1 - pts[i1 + 1]).norm() + (cum[i2] - cum[i1 + 1]) + (q2 - pts[i2]).norm();
        if (q2 - q1).norm() >= old - 1e-12 || !checker.motion_valid(q1, q2) {
            continue;
        }
        let mut next = Vec::with_capacity(pts.len());
        next.extend_from_slice(&pts[..=i1]);
        if q1 != pts[i1] {
            next.push(q1);
        }
        if q2 != pts[i2 + 1] {
            next.push(q2);
        }
        next.extend_from_slice(&pts[i2 + 1..]);
        pts = next;
    }
    pts
}

/// Corner pulling: replace each interior vertex `v` (neighbours `u`, `w`) by the two points
/// `v + t(u − v)`, `v + t(w − v)` for the largest collision-free `t ∈ (0, 1)` found by
/// bisection. Every new segment is a sub-segment of an old one or was checked.
fn pull_corners<C: ValidityChecker + ?Sized>(pts: Vec<Point>, checker: &C) -> Vec<Point> {
    if pts.len() < 3 {
        return pts;
    }
    let mut out = vec![pts[0]];
    for i in 1..pts.len() - 1 {
        let u = *out.last().unwrap_or(&pts[i - 1]);
        let v = pts[i];
        let w = pts[i + 1];
        let (mut lo, mut hi) = (0.0f64, 1.0f64);
        for _ in 0..12 {
            let t = 0.5 * (lo + hi);
            if checker.motion_valid(v + (u - v) * t, v + (w - v) * t) {
                lo = t;
            } else {
                hi = t;
            }
        }
        if lo > 1e-6 {
            let a = v + (u - v) * lo;
            let b = v + (w - v) * lo;
            out.push(a);
            out.push(b);
        } else {
            out.push(v);
        }
    }
    out.push(pts[pts.len() - 1]);
    out
}

/// Shorten a collision-free polyline without ever leaving the free space: line of sight,
/// partial shortcuts and corner pulling, repeated while the length improves by more than
/// 0.1 % (at most `smoothing_rounds`). Deterministic for given parameters (the shortcut
/// RNG is seeded from `params.seed`). Endpoints are kept exactly.
pub fn smooth_path<C: ValidityChecker + ?Sized>(
    pts: Vec<Point>,
    checker: &C,
    params: &PrmParams,
) -> Vec<Point> {
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed ^ 0x5eed_5a0f);
    let mut best = line_of_sight(&pts, checker);
    let mut best_len = polyline_length(&best);
    for _ in 0..params.smoothing_rounds {
        if best.len() <= 2 {
            break;
        }
        let mut cand = partial_shortcuts(best.clone(), checker, &mut rng, params.shortcut_attempts);
        cand = line_of_sight(&cand, checker);
        cand = pull_corners(cand, checker);
        cand = line_of_sight(&cand, checker);
        let len = polyline_length(&cand);
        let improved = len < best_len * (1.0 - 1e-3);
        if len < best_len {
            best = cand;
            best_len = len;
        }
        if !improved {
            break;
        }
    }
    best
}
