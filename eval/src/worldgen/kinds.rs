//! The six layout generators (see the module documentation of [`super`]): maze, rooms,
//! loop, corridor, clutter and open.

use nalgebra::Point2;
use rand::RngExt;
use rand::rngs::ChaCha8Rng;
use rand::seq::SliceRandom;

use super::GenParams;
use super::layout::{Layout, convex_shape, short_side, uni};
use crate::error::EvalError;

pub(super) fn maze(p: &GenParams, size: f64, rng: &mut ChaCha8Rng) -> Result<Layout, EvalError> {
    let (w, h) = (size, short_side(rng, size, 0.65, 1.0));
    let t = if rng.random_bool(0.35) {
        uni(rng, 0.3, 0.5)
    } else {
        p.wall_thickness
    };
    let lo = (p.min_passage + t + 0.3).max(1.8);
    let pitch = uni(rng, lo, lo + 0.8);
    let mut nx = ((w / pitch).round() as usize).max(2);
    let mut ny = ((h / pitch).round() as usize).max(2);
    while nx > 2 && w / nx as f64 - t < p.min_passage + 0.3 {
        nx -= 1;
    }
    while ny > 2 && h / ny as f64 - t < p.min_passage + 0.3 {
        ny -= 1;
    }
    let (cx, cy) = (w / nx as f64, h / ny as f64);
    if cx.min(cy) - t < p.min_passage {
        return Err(EvalError::param(
            "min_passage",
            format!("{} m passages do not fit a maze of {size} m", p.min_passage),
        ));
    }
    // hwall[j][i]: wall on the line y = j·cy between cells (i, j-1) and (i, j);
    // vwall[i][j]: wall on the line x = i·cx between cells (i-1, j) and (i, j).
    let mut hwall = vec![vec![true; nx]; ny + 1];
    let mut vwall = vec![vec![true; ny]; nx + 1];
    let mut visited = vec![vec![false; ny]; nx];
    let first = (rng.random_range(0..nx), rng.random_range(0..ny));
    visited[first.0][first.1] = true;
    let mut stack = vec![first];
    while let Some(&(i, j)) = stack.last() {
        let mut next = Vec::with_capacity(4);
        if i > 0 && !visited[i - 1][j] {
            next.push((i - 1, j));
        }
        if i + 1 < nx && !visited[i + 1][j] {
            next.push((i + 1, j));
        }
        if j > 0 && !visited[i][j - 1] {
            next.push((i, j - 1));
        }
        if j + 1 < ny && !visited[i][j + 1] {
            next.push((i, j + 1));
        }
        if next.is_empty() {
            stack.pop();
            continue;
        }
        let (a, b) = next[rng.random_range(0..next.len())];
        if a != i {
            vwall[i.max(a)][j] = false;
        } else {
            hwall[j.max(b)][i] = false;
        }
        visited[a][b] = true;
        stack.push((a, b));
    }
    // Braid: open about 10 % of the remaining inner walls.
    for row in hwall.iter_mut().take(ny).skip(1) {
        for wall in row.iter_mut() {
            if *wall && rng.random_bool(0.1) {
                *wall = false;
            }
        }
    }
    for col in vwall.iter_mut().take(nx).skip(1) {
        for wall in col.iter_mut() {
            if *wall && rng.random_bool(0.1) {
                *wall = false;
            }
        }
    }
    let mut out = Layout::new(w, h);
    for (j, row) in hwall.iter().enumerate().take(ny).skip(1) {
        let y = j as f64 * cy;
        let mut i = 0;
        while i < nx {
            if !row[i] {
                i += 1;
                continue;
            }
            let i0 = i;
            while i < nx && row[i] {
                i += 1;
            }
            out.hwall(i0 as f64 * cx - t / 2.0, i as f64 * cx + t / 2.0, y, t);
        }
    }
    for (i, col) in vwall.iter().enumerate().take(nx).skip(1) {
        let x = i as f64 * cx;
        let mut j = 0;
        while j < ny {
            if !col[j] {
                j += 1;
                continue;
            }
            let j0 = j;
            while j < ny && col[j] {
                j += 1;
            }
            out.vwall(x, j0 as f64 * cy - t / 2.0, j as f64 * cy + t / 2.0, t);
        }
    }
    Ok(out)
}

/// Grid lines `0 = c_0 < … < c_n = total` with the inner ones jittered by ±12 % of the
/// pitch.
pub(super) fn jittered_lines(rng: &mut ChaCha8Rng, total: f64, n: usize) -> Vec<f64> {
    let pitch = total / n as f64;
    (0..=n)
        .map(|k| {
            if k == 0 || k == n {
                k as f64 * pitch
            } else {
                k as f64 * pitch + uni(rng, -0.12, 0.12) * pitch
            }
        })
        .collect()
}

/// A door `[s, s + width]` on the wall span `[lo, hi]`, at least `margin` from its ends;
/// its start is drawn in the middle fraction `spread` of the feasible interval.
pub(super) fn door(
    rng: &mut ChaCha8Rng,
    p: &GenParams,
    (lo, hi): (f64, f64),
    margin: f64,
    spread: f64,
) -> (f64, f64) {
    let width = uni(rng, p.min_passage, p.min_passage + 0.5)
        .min(hi - lo - 2.0 * margin)
        .max(p.min_passage);
    let (a, b) = (lo + margin, hi - margin - width);
    let (mid, half) = ((a + b) / 2.0, (b - a).max(0.0) * spread / 2.0);
    let s = uni(rng, mid - half, mid + half);
    (s, s + width)
}

/// Wall pieces of `[lo, hi]` outside the sorted, disjoint `doors`.
pub(super) fn pieces(lo: f64, hi: f64, doors: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    let mut a = lo;
    for &(s, e) in doors {
        out.push((a, s));
        a = e;
    }
    out.push((a, hi));
    out
}

pub(super) fn find(parent: &mut [usize], mut k: usize) -> usize {
    while parent[k] != k {
        parent[k] = parent[parent[k]];
        k = parent[k];
    }
    k
}

pub(super) fn rooms(p: &GenParams, size: f64, rng: &mut ChaCha8Rng) -> Layout {
    let (w, h) = (size, short_side(rng, size, 0.6, 1.0));
    let t = p.wall_thickness;
    let rs_lo = (p.min_passage + 3.0 * t + 2.0).max(4.0);
    let rs = uni(rng, rs_lo, rs_lo + 2.0);
    let mut nx = ((w / rs).round() as usize).max(1);
    let ny = ((h / rs).round() as usize).max(1);
    if nx * ny < 2 {
        nx = 2;
    }
    let xs = jittered_lines(rng, w, nx);
    let ys = jittered_lines(rng, h, ny);
    // Shared walls: (room a, room b, vertical?, line coordinate, span lo, span hi).
    let mut edges: Vec<(usize, usize, bool, f64, f64, f64)> = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            let k = j * nx + i;
            if i + 1 < nx {
                edges.push((k, k + 1, true, xs[i + 1], ys[j], ys[j + 1]));
            }
            if j + 1 < ny {
                edges.push((k, k + nx, false, ys[j + 1], xs[i], xs[i + 1]));
            }
        }
    }
    edges.shuffle(rng);
    let mut parent: Vec<usize> = (0..nx * ny).collect();
    let mut out = Layout::new(w, h);
    let margin = t / 2.0 + 0.3;
    for &(a, b, vertical, c, lo, hi) in &edges {
        let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
        let tree = ra != rb;
        if tree {
            parent[ra] = rb;
        }
        let doors = if tree || rng.random_bool(0.3) {
            vec![door(rng, p, (lo, hi), margin, 0.6)]
        } else {
            Vec::new()
        };
        for (s, e) in pieces(lo - t / 2.0, hi + t / 2.0, &doors) {
            if vertical {
                out.vwall(c, s, e, t);
            } else {
                out.hwall(s, e, c, t);
            }
        }
    }
    // Furniture.
    let mut boxes = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            for _ in 0..rng.random_range(0..3) {
                for _try in 0..20 {
                    let c = Point2::new(uni(rng, xs[i], xs[i + 1]), uni(rng, ys[j], ys[j + 1]));
                    let poly = convex_shape(rng, c, (0.4, 1.2), (0.3, 0.6), None);
                    if out.push_separated(&mut boxes, poly, p.min_passage) {
                        break;
                    }
                }
            }
        }
    }
    out
}

/// A solid rectangle `[x0, x1] × [y0, y1]` with, on each side and with probability ½,
/// a rectangular notch (an alcove of the corridor around it): 1.2–3 m long, 0.5–1.5 m
/// deep (at most a third of the block across), at least 1.8 m from the corners, so
/// notches never meet and the polygon stays simple. Counter-clockwise.
pub(super) fn notched_block(
    rng: &mut ChaCha8Rng,
    x0: f64,
    y0: f64,
    x1: f64,
    y1: f64,
) -> Vec<Point2<f64>> {
    const CORNER: f64 = 1.8;
    let mut notch = |s0: f64, s1: f64, across: f64| -> Option<(f64, f64, f64)> {
        let room = s1 - s0 - 2.0 * CORNER;
        if room < 1.2 || across < 1.5 || !rng.random_bool(0.5) {
            return None;
        }
        let len = uni(rng, 1.2, room.min(3.0));
        let depth = uni(rng, 0.5, (across / 3.0).min(1.5));
        let a = uni(rng, s0 + CORNER, s1 - CORNER - len);
        Some((a, a + len, depth))
    };
    let (bottom, right, top, left) = (
        notch(x0, x1, y1 - y0),
        notch(y0, y1, x1 - x0),
        notch(x0, x1, y1 - y0),
        notch(y0, y1, x1 - x0),
    );
    let mut v = vec![Point2::new(x0, y0)];
    if let Some((a, b, d)) = bottom {
        v.extend([(a, y0), (a, y0 + d), (b, y0 + d), (b, y0)].map(|(x, y)| Point2::new(x, y)));
    }
    v.push(Point2::new(x1, y0));
    if let Some((a, b, d)) = right {
        v.extend([(x1, a), (x1 - d, a), (x1 - d, b), (x1, b)].map(|(x, y)| Point2::new(x, y)));
    }
    v.push(Point2::new(x1, y1));
    if let Some((a, b, d)) = top {
        v.extend([(b, y1), (b, y1 - d), (a, y1 - d), (a, y1)].map(|(x, y)| Point2::new(x, y)));
    }
    v.push(Point2::new(x0, y1));
    if let Some((a, b, d)) = left {
        v.extend([(x0, b), (x0 + d, b), (x0 + d, a), (x0, a)].map(|(x, y)| Point2::new(x, y)));
    }
    v
}

pub(super) fn ring(p: &GenParams, size: f64, rng: &mut ChaCha8Rng) -> Layout {
    let wlo = (p.min_passage + 0.3).max(1.6);
    let whi = (wlo + 1.0).max(2.8);
    let (wl, wr, wb, wt) = (
        uni(rng, wlo, whi),
        uni(rng, wlo, whi),
        uni(rng, wlo, whi),
        uni(rng, wlo, whi),
    );
    // A size too small for the corridors makes the frame larger than `size`, which
    // `generate_with` reports as a `min_passage` fault.
    let w = size.max(wl + wr + 2.0);
    let h = short_side(rng, size, 0.6, 1.0).max(wb + wt + 2.0);
    let mut out = Layout::new(w, h);
    let (bx0, by0, bx1, by1) = (wl, wb, w - wr, h - wt);
    // One block, or (half the time, when there is room) two blocks split by a cross
    // corridor across the longer side of the block: a figure eight.
    let wc = uni(rng, wlo, whi);
    let mut blocks = vec![(bx0, by0, bx1, by1)];
    let split = rng.random_bool(0.5);
    if split && bx1 - bx0 >= by1 - by0 && bx1 - bx0 >= wc + 4.0 {
        let xm = uni(rng, bx0 + 2.0 + wc / 2.0, bx1 - 2.0 - wc / 2.0);
        blocks = vec![
            (bx0, by0, xm - wc / 2.0, by1),
            (xm + wc / 2.0, by0, bx1, by1),
        ];
    } else if split && by1 - by0 > bx1 - bx0 && by1 - by0 >= wc + 4.0 {
        let ym = uni(rng, by0 + 2.0 + wc / 2.0, by1 - 2.0 - wc / 2.0);
        blocks = vec![
            (bx0, by0, bx1, ym - wc / 2.0),
            (bx0, ym + wc / 2.0, bx1, by1),
        ];
    }
    for (x0, y0, x1, y1) in blocks {
        out.polys.push(notched_block(rng, x0, y0, x1, y1));
    }
    // Bumps on the outer wall: side 0 bottom, 1 top, 2 left, 3 right; each leaves at
    // least `min_passage` to the block's side line and keeps `min_passage` from the
    // corners and from the other bumps of its side.
    for (side, width) in [wb, wt, wl, wr].into_iter().enumerate() {
        let slack = width - p.min_passage;
        if slack < 0.35 {
            continue;
        }
        let (lo, hi) = if side < 2 {
            (bx0 + p.min_passage, bx1 - p.min_passage)
        } else {
            (by0 + p.min_passage, by1 - p.min_passage)
        };
        let mut placed: Vec<(f64, f64)> = Vec::new();
        for _ in 0..rng.random_range(0..3) {
            let len = uni(rng, 0.3, 1.2);
            let depth = uni(rng, 0.25, (slack - 0.05).min(1.2));
            let a = uni(rng, lo, hi - len);
            if a + len > hi
                || placed
                    .iter()
                    .any(|&(s, e)| a < e + p.min_passage && a + len > s - p.min_passage)
            {
                continue;
            }
            placed.push((a, a + len));
            let e = a + len;
            match side {
                0 => out.rect(a, 0.0, e, depth),
                1 => out.rect(a, h - depth, e, h),
                2 => out.rect(0.0, a, depth, e),
                _ => out.rect(w - depth, a, w, e),
            }
        }
    }
    out
}

/// Cuts `0 = c_0 < … < c_n = total` with gaps drawn in `[lo, hi)`; the last gap is at
/// least `lo` (a short remainder joins the previous gap).
pub(super) fn partition(rng: &mut ChaCha8Rng, total: f64, lo: f64, hi: f64) -> Vec<f64> {
    let mut cuts = vec![0.0];
    let mut x = 0.0;
    loop {
        let g = uni(rng, lo, hi);
        if total - (x + g) < lo {
            cuts.push(total);
            return cuts;
        }
        x += g;
        cuts.push(x);
    }
}

pub(super) fn corridor(p: &GenParams, size: f64, rng: &mut ChaCha8Rng) -> Layout {
    let t = p.wall_thickness;
    let w = size;
    let wc = uni(
        rng,
        (p.min_passage + 0.3).max(1.6),
        (p.min_passage + 1.0).max(2.4),
    );
    let base = (0.2 * size).clamp(2.6, 5.0);
    let mut db = base * uni(rng, 0.85, 1.15);
    let mut dt = base * uni(rng, 0.85, 1.15);
    // Keep the short side at most 90 % of the long one.
    let budget = 0.9 * size - t - wc;
    if db + dt > budget {
        let f = budget / (db + dt);
        db *= f;
        dt *= f;
    }
    let (yb, yt) = (db, db + t + wc);
    let h = yt + dt;
    let mut out = Layout::new(w, h);
    let margin = t / 2.0 + 0.3;
    let rw_lo = (p.min_passage + 2.0 * margin + 0.8).max(3.0);
    // Bottom rooms span [0, yb], top rooms [yt, h]; the corridor wall of each side
    // lies on y = yb (resp. yt).
    for (wall_y, y_far) in [(yb, 0.0), (yt, h)] {
        let cuts = partition(rng, w, rw_lo, rw_lo + 2.0);
        let mut doors = Vec::new();
        for k in 0..cuts.len() - 1 {
            doors.push(door(rng, p, (cuts[k], cuts[k + 1]), margin, 1.0));
        }
        for (s, e) in pieces(0.0, w, &doors) {
            out.hwall(s, e, wall_y, t);
        }
        let (ylo, yhi) = if y_far < wall_y {
            (0.0, wall_y)
        } else {
            (wall_y, h)
        };
        for &x in &cuts[1..cuts.len() - 1] {
            // Clear span of the partition wall, from the outer wall to the corridor wall.
            let (clo, chi) = if y_far < wall_y {
                (0.0, wall_y - t / 2.0)
            } else {
                (wall_y + t / 2.0, h)
            };
            let doors = if rng.random_bool(0.3) && chi - clo - 2.0 * margin >= p.min_passage {
                vec![door(rng, p, (clo, chi), margin, 1.0)]
            } else {
                Vec::new()
            };
            for (s, e) in pieces(ylo, yhi, &doors) {
                out.vwall(x, s, e, t);
            }
        }
    }
    out
}

pub(super) fn clutter(p: &GenParams, size: f64, rng: &mut ChaCha8Rng) -> Layout {
    let (w, h) = (size, short_side(rng, size, 0.6, 1.0));
    let mut out = Layout::new(w, h);
    let target = (w * h / uni(rng, 3.5, 5.5)).round() as usize;
    let mut placed = 0;
    let mut boxes = Vec::new();
    for _ in 0..30 * target {
        if placed >= target {
            break;
        }
        let c = Point2::new(uni(rng, 0.0, w), uni(rng, 0.0, h));
        let poly = convex_shape(rng, c, (0.3, 1.0), (0.25, 0.6), Some((0.8, 1.8)));
        if out.push_separated(&mut boxes, poly, p.min_passage) {
            placed += 1;
        }
    }
    out
}

pub(super) fn open(p: &GenParams, size: f64, rng: &mut ChaCha8Rng) -> Layout {
    let (w, h) = (size, short_side(rng, size, 0.6, 1.0));
    let mut out = Layout::new(w, h);
    let n = rng.random_range(0..4);
    let mut placed = 0;
    let mut boxes = Vec::new();
    for _ in 0..200 {
        if placed >= n {
            break;
        }
        let c = Point2::new(uni(rng, 0.0, w), uni(rng, 0.0, h));
        let poly = convex_shape(rng, c, (0.6, 2.5), (0.4, 1.0), None);
        if out.push_separated(&mut boxes, poly, p.min_passage) {
            placed += 1;
        }
    }
    out
}
