//! Pictures: the exploration map (`map.svg`, `map.png`) and the policy benchmark plot.
//!
//! The map shows the world (walls, obstacles in grey), the final TFG edges (blue), the
//! driven path (black, start marked by a ring), the final goal, and each landmark as a
//! disc coloured by how well its triplets are known: the mean ISC of the canonical
//! triplets that contain it, from red (0, unknown) through yellow to green (1, certain);
//! landmarks never seen are drawn hollow. The SVG carries a title and a legend; the PNG
//! has the same drawing without text (the build has no system fonts).
//!
//! Drawn with plotters (SVG and bitmap backends); `O(T + E + L + ΣP)` primitives.

use std::collections::BTreeMap;
use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::error::EvalError;
use crate::record::{Estimate, TfgEdge};
use crate::world::World;

/// What the map picture shows.
#[derive(Debug, Clone)]
pub struct MapPlot<'a> {
    /// The world.
    pub world: &'a World,
    /// True poses `[x, y, theta]`.
    pub trajectory: &'a [[f64; 3]],
    /// TFG obstacle surfaces.
    pub tfg_edges: &'a [TfgEdge],
    /// Per landmark id: mean ISC of its canonical triplets (0..1).
    pub landmark_knowledge: BTreeMap<u32, f64>,
    /// Landmark ids seen at least once.
    pub observed: &'a [u32],
    /// Title (SVG only).
    pub title: String,
}

const PX_PER_M: f64 = 60.0;
const MARGIN: f64 = 30.0;
const LEGEND_H: f64 = 40.0;

/// Mean ISC of the canonical triplets containing each landmark (0 when unknown). The
/// denominator is the number of canonical triplets containing the landmark, so an
/// unknown triplet counts as 0. `O(m + L)`.
pub fn landmark_knowledge(world: &World, estimates: &[Estimate]) -> BTreeMap<u32, f64> {
    let n = world.landmarks.len();
    let per = if n >= 3 { (n - 1) * (n - 2) / 2 } else { 0 };
    let mut sum: BTreeMap<u32, f64> = world.landmark_ids().into_iter().map(|i| (i, 0.0)).collect();
    for e in estimates {
        if !(e.id[0] < e.id[1] && e.id[1] < e.id[2]) {
            continue;
        }
        let Ok(d) = qmap::dist::Dist::from_weights(&e.p) else {
            continue;
        };
        let isc = d.isc();
        for k in e.id {
            if let Some(s) = sum.get_mut(&k) {
                *s += isc;
            }
        }
    }
    if per > 0 {
        for v in sum.values_mut() {
            *v /= per as f64;
        }
    }
    sum
}

/// Red → yellow → green for `t` in [0, 1].
fn knowledge_colour(t: f64) -> RGBColor {
    let t = t.clamp(0.0, 1.0);
    let (r, g) = if t < 0.5 {
        (1.0, 2.0 * t)
    } else {
        (2.0 * (1.0 - t), 1.0)
    };
    RGBColor((r * 220.0) as u8, (g * 190.0) as u8, 40)
}

fn size(world: &World, text: bool) -> (u32, u32) {
    let b = world.bounds;
    let w = (b[2] - b[0]) * PX_PER_M + 2.0 * MARGIN;
    let h = (b[3] - b[1]) * PX_PER_M + 2.0 * MARGIN + if text { LEGEND_H } else { 0.0 };
    (w.ceil() as u32, h.ceil() as u32)
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    plot: &MapPlot<'_>,
    text: bool,
) -> Result<(), String> {
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    let b = plot.world.bounds;
    let top = if text { LEGEND_H } else { 0.0 };
    let px = |x: f64, y: f64| -> (i32, i32) {
        (
            (MARGIN + (x - b[0]) * PX_PER_M).round() as i32,
            (top + MARGIN + (b[3] - y) * PX_PER_M).round() as i32,
        )
    };
    root.fill(&WHITE).map_err(e)?;
    // Walls.
    root.draw(&Rectangle::new(
        [px(b[0], b[3]), px(b[2], b[1])],
        ShapeStyle::from(&BLACK).stroke_width(3),
    ))
    .map_err(e)?;
    for o in &plot.world.obstacles {
        let pts: Vec<(i32, i32)> = o.polygon.iter().map(|v| px(v[0], v[1])).collect();
        root.draw(&Polygon::new(pts.clone(), RGBColor(170, 170, 170).filled()))
            .map_err(e)?;
        let mut ring = pts;
        ring.push(ring[0]);
        root.draw(&PathElement::new(
            ring,
            RGBColor(90, 90, 90).stroke_width(1),
        ))
        .map_err(e)?;
    }
    // TFG edges.
    for t in plot.tfg_edges {
        root.draw(&PathElement::new(
            vec![px(t.a[0], t.a[1]), px(t.b[0], t.b[1])],
            RGBColor(30, 90, 220).stroke_width(3),
        ))
        .map_err(e)?;
        for p in [t.a, t.b] {
            root.draw(&Circle::new(
                px(p[0], p[1]),
                2,
                RGBColor(30, 90, 220).filled(),
            ))
            .map_err(e)?;
        }
    }
    // Driven path.
    if plot.trajectory.len() >= 2 {
        let pts: Vec<(i32, i32)> = plot.trajectory.iter().map(|p| px(p[0], p[1])).collect();
        root.draw(&PathElement::new(pts, BLACK.stroke_width(2)))
            .map_err(e)?;
    }
    if let (Some(s), Some(f)) = (plot.trajectory.first(), plot.trajectory.last()) {
        let r = (plot.world.robot.radius * PX_PER_M).round() as i32;
        root.draw(&Circle::new(px(s[0], s[1]), r, BLACK.stroke_width(2)))
            .map_err(e)?;
        root.draw(&Circle::new(px(f[0], f[1]), r, BLACK.filled()))
            .map_err(e)?;
        let h = (
            f[0] + plot.world.robot.radius * 1.8 * f[2].cos(),
            f[1] + plot.world.robot.radius * 1.8 * f[2].sin(),
        );
        root.draw(&PathElement::new(
            vec![px(f[0], f[1]), px(h.0, h.1)],
            BLACK.stroke_width(3),
        ))
        .map_err(e)?;
    }
    // Landmarks.
    for l in &plot.world.landmarks {
        let r = ((l.radius * PX_PER_M).round() as i32).max(5);
        let k = plot.landmark_knowledge.get(&l.id).copied().unwrap_or(0.0);
        let c = knowledge_colour(k);
        if plot.observed.contains(&l.id) {
            root.draw(&Circle::new(px(l.x, l.y), r, c.filled()))
                .map_err(e)?;
        }
        root.draw(&Circle::new(px(l.x, l.y), r, BLACK.stroke_width(1)))
            .map_err(e)?;
        if text {
            let (x, y) = px(l.x, l.y);
            root.draw(&Text::new(
                l.id.to_string(),
                (x + r + 2, y - r - 10),
                ("sans-serif", 13).into_font().color(&BLACK),
            ))
            .map_err(e)?;
        }
    }
    if text {
        root.draw(&Text::new(
            plot.title.clone(),
            (MARGIN as i32, 8),
            ("sans-serif", 16).into_font().color(&BLACK),
        ))
        .map_err(e)?;
        let y = 30;
        let mut x = MARGIN as i32;
        for (i, label) in ["0", "0.25", "0.5", "0.75", "1"].iter().enumerate() {
            root.draw(&Circle::new(
                (x + 6, y),
                6,
                knowledge_colour(i as f64 / 4.0).filled(),
            ))
            .map_err(e)?;
            root.draw(&Text::new(
                label.to_string(),
                (x + 15, y - 7),
                ("sans-serif", 12).into_font().color(&BLACK),
            ))
            .map_err(e)?;
            x += 55;
        }
        root.draw(&Text::new(
            "landmark: mean ISC of its triplets (hollow = never seen)   blue: TFG surfaces   black: driven path".to_string(),
            (x + 10, y - 7),
            ("sans-serif", 12).into_font().color(&BLACK),
        ))
        .map_err(e)?;
    }
    root.present().map_err(e)?;
    Ok(())
}

/// The map as an SVG document.
pub fn map_svg(plot: &MapPlot<'_>) -> Result<String, EvalError> {
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, size(plot.world, true)).into_drawing_area();
        draw(&root, plot, true)
            .map_err(|m| EvalError::Upstream(format!("plotting map.svg: {m}")))?;
    }
    Ok(out)
}

/// The map as a PNG file at `path` (no text).
pub fn map_png(plot: &MapPlot<'_>, path: &Path) -> Result<(), EvalError> {
    let root = BitMapBackend::new(path, size(plot.world, false)).into_drawing_area();
    draw(&root, plot, false).map_err(|m| EvalError::Upstream(format!("plotting map.png: {m}")))
}

/// One policy's curve for the benchmark plot: `(path length, mean ISC, map accuracy)`.
#[derive(Debug, Clone)]
pub struct Series {
    /// Policy name.
    pub name: String,
    /// Points `(path_length, mean_isc, map_accuracy)`, sorted by path length.
    pub points: Vec<(f64, f64, f64)>,
}

const SERIES_COLOURS: [RGBColor; 4] = [
    RGBColor(200, 40, 40),
    RGBColor(30, 90, 220),
    RGBColor(40, 150, 60),
    RGBColor(140, 60, 160),
];

/// The benchmark plot as SVG: two panels, mean ISC and map accuracy against path
/// length, one line per policy. `O(points)`.
pub fn bench_svg(series: &[Series], title: &str) -> Result<String, EvalError> {
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (1000, 420)).into_drawing_area();
        bench_draw(&root, series, title)
            .map_err(|m| EvalError::Upstream(format!("plotting bench: {m}")))?;
    }
    Ok(out)
}

fn bench_draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    series: &[Series],
    title: &str,
) -> Result<(), String> {
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let root = root.titled(title, ("sans-serif", 18)).map_err(e)?;
    let xmax = series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.0))
        .fold(1.0f64, f64::max);
    let panels = root.split_evenly((1, 2));
    for (pi, area) in panels.iter().enumerate() {
        let label = if pi == 0 { "mean ISC" } else { "map accuracy" };
        let mut chart = ChartBuilder::on(area)
            .margin(12)
            .x_label_area_size(35)
            .y_label_area_size(45)
            .caption(label, ("sans-serif", 15))
            .build_cartesian_2d(0.0..xmax * 1.02, 0.0..1.0)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc("path length (m)")
            .y_desc(label)
            .draw()
            .map_err(e)?;
        for (k, s) in series.iter().enumerate() {
            let c = SERIES_COLOURS[k % SERIES_COLOURS.len()];
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .map(|p| (p.0, if pi == 0 { p.1 } else { p.2 }))
                .collect();
            chart
                .draw_series(LineSeries::new(pts, c.stroke_width(2)))
                .map_err(e)?
                .label(s.name.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(e)?;
    }
    root.present().map_err(e)?;
    Ok(())
}

/// Reliability diagrams as SVG: for the observed and the predicted estimates, accuracy
/// against mean top probability per bin, one line per `(name, observed, composed)` entry
/// (a policy), with the diagonal of perfect calibration; ECE in the legend. `O(bins)`.
pub fn reliability_svg(
    entries: &[(
        String,
        crate::record::SourceScore,
        crate::record::SourceScore,
    )],
) -> Result<String, EvalError> {
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (1000, 460)).into_drawing_area();
        let e = |x: DrawingAreaErrorKind<std::io::Error>| x.to_string();
        let draw = || -> Result<(), String> {
            root.fill(&WHITE).map_err(e)?;
            let root = root
                .titled(
                    "reliability of the map's estimates (top probability)",
                    ("sans-serif", 16),
                )
                .map_err(e)?;
            let panels = root.split_evenly((1, 2));
            for (pi, area) in panels.iter().enumerate() {
                let label = if pi == 0 { "observed" } else { "predicted" };
                let mut chart = ChartBuilder::on(area)
                    .margin(12)
                    .x_label_area_size(35)
                    .y_label_area_size(45)
                    .caption(label, ("sans-serif", 15))
                    .build_cartesian_2d(0.0..1.0, 0.0..1.0)
                    .map_err(e)?;
                chart
                    .configure_mesh()
                    .x_desc("mean top probability")
                    .y_desc("accuracy")
                    .draw()
                    .map_err(e)?;
                chart
                    .draw_series(LineSeries::new(
                        vec![(0.0, 0.0), (1.0, 1.0)],
                        BLACK.mix(0.4).stroke_width(1),
                    ))
                    .map_err(e)?;
                for (k, (name, obs, comp)) in entries.iter().enumerate() {
                    let s = if pi == 0 { obs } else { comp };
                    let c = SERIES_COLOURS[k % SERIES_COLOURS.len()];
                    let pts: Vec<(f64, f64)> =
                        s.reliability.bins().iter().map(|b| (b[0], b[1])).collect();
                    chart
                        .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))
                        .map_err(e)?
                        .label(format!("{name} (n = {}, ECE {:.3})", s.triplets, s.ece))
                        .legend(move |(x, y)| {
                            PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2))
                        });
                    chart
                        .draw_series(pts.into_iter().map(|p| Circle::new(p, 3, c.filled())))
                        .map_err(e)?;
                }
                chart
                    .configure_series_labels()
                    .background_style(WHITE.mix(0.8))
                    .border_style(BLACK)
                    .position(SeriesLabelPosition::UpperLeft)
                    .draw()
                    .map_err(e)?;
            }
            root.present().map_err(e)?;
            Ok(())
        };
        draw().map_err(|m| EvalError::Upstream(format!("plotting reliability: {m}")))?;
    }
    Ok(out)
}

/// One line of the scale plot: a name and `(n, value)` points.
#[derive(Debug, Clone, PartialEq)]
pub struct ScaleSeries {
    /// Legend.
    pub name: String,
    /// `(n, value)`, ascending `n`.
    pub points: Vec<(f64, f64)>,
}

/// The scale plot as SVG: decision time (ms) and peak memory (MB) against the number of
/// landmarks, both on log axes, one line per series; `title` carries the fitted
/// exponents. `O(points)`.
pub fn scale_svg(
    time: &[ScaleSeries],
    memory: &[ScaleSeries],
    title: &str,
) -> Result<String, EvalError> {
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (1000, 430)).into_drawing_area();
        let draw = || -> Result<(), String> {
            let e = |x: DrawingAreaErrorKind<std::io::Error>| x.to_string();
            root.fill(&WHITE).map_err(e)?;
            let root = root.titled(title, ("sans-serif", 16)).map_err(e)?;
            let panels = root.split_evenly((1, 2));
            for (pi, (area, series)) in panels.iter().zip([time, memory]).enumerate() {
                let pts = series.iter().flat_map(|s| s.points.iter().copied());
                let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, 0.0f64, f64::MAX, 0.0f64);
                for (x, y) in pts.filter(|p| p.0 > 0.0 && p.1 > 0.0) {
                    x0 = x0.min(x);
                    x1 = x1.max(x);
                    y0 = y0.min(y);
                    y1 = y1.max(y);
                }
                if x1 <= 0.0 {
                    (x0, x1, y0, y1) = (1.0, 10.0, 1.0, 10.0);
                }
                let label = if pi == 0 {
                    "decision time (ms)"
                } else {
                    "peak memory (MB)"
                };
                let mut chart = ChartBuilder::on(area)
                    .margin(12)
                    .x_label_area_size(35)
                    .y_label_area_size(55)
                    .caption(label, ("sans-serif", 14))
                    .build_cartesian_2d(
                        (x0 * 0.8..x1 * 1.25).log_scale(),
                        (y0 * 0.5..y1 * 2.0).log_scale(),
                    )
                    .map_err(e)?;
                chart
                    .configure_mesh()
                    .x_desc("landmarks")
                    .y_desc(label)
                    .draw()
                    .map_err(e)?;
                for (k, s) in series.iter().enumerate() {
                    let c = SERIES_COLOURS[k % SERIES_COLOURS.len()];
                    let p: Vec<(f64, f64)> = s
                        .points
                        .iter()
                        .copied()
                        .filter(|p| p.0 > 0.0 && p.1 > 0.0)
                        .collect();
                    chart
                        .draw_series(LineSeries::new(p.clone(), c.stroke_width(2)))
                        .map_err(e)?
                        .label(s.name.clone())
                        .legend(move |(x, y)| {
                            PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2))
                        });
                    chart
                        .draw_series(p.into_iter().map(|q| Circle::new(q, 3, c.filled())))
                        .map_err(e)?;
                }
                chart
                    .configure_series_labels()
                    .background_style(WHITE.mix(0.8))
                    .border_style(BLACK)
                    .position(SeriesLabelPosition::UpperLeft)
                    .draw()
                    .map_err(e)?;
            }
            root.present().map_err(e)?;
            Ok(())
        };
        draw().map_err(|m| EvalError::Upstream(format!("plotting scale: {m}")))?;
    }
    Ok(out)
}
