//! The UTIAS multi-robot data set (MRCLAM) format: a reader, the seed's per-triplet
//! evaluation on it, and a synthetic exporter that writes the same layout from the
//! simulator.
//!
//! # The format
//!
//! A data set is a folder of whitespace-separated text files. Each file starts with 4
//! comment lines beginning with `#`; columns are separated by tabs and spaces mixed (the
//! reader splits on any run of whitespace and skips every line starting with `#` and
//! blank lines). Time is Unix epoch seconds.
//! - `Barcodes.dat`: `subject barcode`. Subjects 1–5 are the robots, 6–20 the landmarks.
//! - `Landmark_Groundtruth.dat`: `subject x y x_sd y_sd` (metres).
//! - `Robot{n}_Odometry.dat`: `time v ω`, the forward-speed and yaw-rate *commands*
//!   (m/s, rad/s), at irregular times, about 67 Hz. A row's command holds until the next
//!   row.
//! - `Robot{n}_Measurement.dat`: `time barcode range bearing` (m, rad counter-clockwise
//!   from the heading). The column the original header calls "Subject #" holds the
//!   *barcode*, mapped to a subject through `Barcodes.dat`. Rows that sight another robot
//!   (subjects 1–5) are dropped, and so are rows with a barcode `Barcodes.dat` does not
//!   list, each with a count. Rows sharing a timestamp are one camera frame.
//! - `Robot{n}_Groundtruth.dat`: `time x y θ`, on its own clock (optional here).
//!
//! A malformed line — wrong column count, a non-number, a non-finite value, a subject or
//! barcode that is not a non-negative integer, a subject outside its range, a
//! duplicate, a negative range or standard deviation, time going backwards — is an error
//! naming `FILE:LINE`.
//!
//! # Poses and views
//!
//! The odometry commands are integrated exactly (unicycle arcs, each command held from its
//! row's time to the next row's) from the pose (0, 0, 0) at the first odometry time; the
//! pose at a camera frame's time is the arc from the preceding row — the clocks differ, so
//! poses are interpolated, never taken from the nearest row. The ground truth is
//! interpolated linearly (angles along the shorter arc) at any time inside its span. Every
//! frame seeing at least three landmarks is a *view*: its pose and the bearing (and
//! range) of each landmark.
//!
//! # Estimation, as the seed did
//!
//! Every canonical triplet `[a, b, c]` (subjects `a < b < c`, read AB:C) seen together in
//! some views is estimated from its own views. Dead reckoning drifts, so its views come
//! from one *window* of the log: one over which the heading's standard deviation under
//! the odometry noise model (`k_θθ·Σ|Δθ| + k_θs·Σ|Δs|`, exact for the heading) grows by at
//! most `max_heading_sd_deg` from the window's first view. Of the windows starting at (up
//! to 64 of) the triplet's views, the one with the most views at least `min_baseline_m`
//! apart (1 m for the chain methods, 0.25 m for `posed`) is used, and from it at most
//! `max_views` by farthest-point sampling, in time order. With ground-truth poses the
//! whole log is one window. Methods:
//! - `fast` / `full`: `qmap::estimate` (the seed's chain, geometry only / with noise
//!   draws) on the azimuths and the heading of each move to the next chosen view, in the
//!   camera frame, from the integrated poses (bearings only). The direction of a move
//!   comes from dead reckoning between its two views, so its noise is the odometry's: the
//!   chain's heading noise σψ is `heading_noise_deg` and the largest standard deviation
//!   of a move's direction under `odom` added in quadrature (first order:
//!   `uᵀΣu`, `Σ` the covariance of the pose at the move's end given its start, `u` the
//!   gradient of the direction, `(−d_y, d_x)/|d|²` for the move `d`). Inside a window of
//!   8° of heading drift this is a few degrees (median about 6° on the synthetic logs), not
//!   the 2° of a single move;
//! - `posed`: `qmap::refine::refine_triplet_posed`, the explorer's estimator: the poses
//!   as priors — the first chosen view known to `pose_floor_*`, every later one with the
//!   covariance of the dead reckoning since the first (the odometry noise model `odom`
//!   propagated along the commands, plus the floors) — and, with `range-bearing`, the
//!   ranges.
//!
//! `posed` is the default: on synthetic logs with MRCLAM-like noise (from
//! [`export_synthetic`]) it is the best calibrated of the three, from bearings alone and
//! more so with ranges. The chain methods are overconfident on these logs even with
//! ground-truth poses: the views of a ±35° camera are close together relative to the
//! landmarks' distance, where the chain's folds and near-tangent intersections make the
//! Laplace weights of `fast` too narrow (the README's real-data table has the figures).
//!
//! The *full map* puts every canonical triplet of the landmarks seen in views into a
//! `qmap::graph::TripletGraph`, sets the estimated ones as observed and propagates
//! (greedy by default, or loopy BP); the triplets reached but never seen together are the
//! *composed* ones.
//!
//! # Scores
//!
//! The truth of `[a, b, c]` is `qmap::edc::classify` of the three positions in
//! `Landmark_Groundtruth.dat`. Per row (observed, uniform on the same triplets,
//! composed): quartiles `[p25, p50, p75]` of DMSE, gmd, entropy and GT rating
//! (`qmap::metrics`), the mean Brier score (= mean DMSE²), the mean log score
//! (ln P(truth), floored at ln 10⁻⁶), the argmax accuracy (ties shared) and the expected
//! calibration error ECE = Σ_b (n_b/N)·|accuracy_b − confidence_b| over 10 equal bins of
//! the top probability. A triplet whose estimator refuses its views is scored as the
//! uniform distribution and counted in `failures`.
//!
//! # Synthetic export
//!
//! [`export_synthetic`] drives the simulator's robot in a world on a random waypoint walk
//! (PRM paths between random free waypoints, followed at `speed`), with a camera of
//! `fov_deg` field of view and MRCLAM-like noise, and writes the five files with every
//! quirk: 4 header lines, mixed tab/space separators, barcodes, sightings of a fake second
//! robot, an unlisted barcode now and then, odometry rows at irregular 10–20 ms
//! intervals (the measured motion of each interval as its command) and the ground truth
//! on a clock of its own (another rate and an offset).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Point2};
use qmap::dist::Dist;
use qmap::edc::State;
use qmap::estimate::{EstimatorParams, Method as ChainMethod, MoveLength, Noise, View};
use qmap::graph::{GraphParams, Method as PropMethod, TripletGraph, TripletId};
use qmap::propagate::BpParams;
use qmap::refine::{PosePrior, RefineParams, refine_triplet_posed};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::EvalError;
use crate::sim::{Command, OdomNoise, Sim, SimParams, wrap_angle};
use crate::world::World;

mod evaluate;
mod export;
mod poses;
mod reader;

pub use evaluate::*;
pub use export::*;
pub use poses::*;
pub use reader::*;

/// Robots are subjects `1..=ROBOTS`.
pub const ROBOTS: u32 = 5;
/// The largest subject number (landmarks are `ROBOTS + 1..=MAX_SUBJECT`).
pub const MAX_SUBJECT: u32 = 20;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dead_reckoning_integrates_arcs_and_interpolates() {
        let rows = [
            OdomRow {
                t: 10.0,
                v: 1.0,
                omega: 0.0,
            },
            OdomRow {
                t: 12.0,
                v: 0.0,
                omega: std::f64::consts::FRAC_PI_2,
            },
            OdomRow {
                t: 13.0,
                v: 0.0,
                omega: 0.0,
            },
        ];
        let dr = DeadReckoning::new(&rows, [0.0, 0.0, 0.0]);
        let p = dr.pose_at(11.0);
        assert!((p[0] - 1.0).abs() < 1e-12 && p[1].abs() < 1e-12);
        let p = dr.pose_at(12.5);
        assert!((p[0] - 2.0).abs() < 1e-12 && (p[2] - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
        let p = dr.pose_at(20.0);
        assert!((p[2] - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        // Covariance grows with distance: 2 m straight gives σ²_x = 2·k_ss.
        let n = OdomNoise::default();
        let c = dr.relative_cov(10.0, 12.0, &n);
        assert!((c[0][0] - 2.0 * n.trans_per_m).abs() < 1e-12);
        assert!(c[1][1] > 0.0 && c[2][2] > 0.0);
        let c0 = dr.relative_cov(11.0, 11.0, &n);
        assert_eq!(c0, [[0.0; 3]; 3]);
    }

    #[test]
    fn groundtruth_interpolates_the_shorter_arc() {
        let g = [
            GtRow {
                t: 0.0,
                x: 0.0,
                y: 0.0,
                theta: 3.0,
            },
            GtRow {
                t: 1.0,
                x: 1.0,
                y: 2.0,
                theta: -3.0,
            },
        ];
        let p = groundtruth_at(&g, 0.5).unwrap();
        assert!((p[0] - 0.5).abs() < 1e-12 && (p[1] - 1.0).abs() < 1e-12);
        assert!(p[2].abs() > 3.0, "{}", p[2]);
        assert!(groundtruth_at(&g, 1.5).is_none());
    }

    #[test]
    fn ece_of_calibrated_and_overconfident_sets() {
        let s = |k: u8| State::new(k).unwrap();
        // Always certain and always right: 0.
        let right: Vec<(Dist, State)> = (1..=20).map(|k| (Dist::one_hot(s(k)), s(k))).collect();
        assert_eq!(ece(&right), 0.0);
        // Always certain, right half the time: 0.5.
        let half: Vec<(Dist, State)> = (1..=20)
            .map(|k| {
                (
                    Dist::one_hot(s(k)),
                    s(if k % 2 == 0 { k } else { (k % 20) + 1 }),
                )
            })
            .collect();
        assert!((ece(&half) - 0.5).abs() < 1e-12);
        // Uniform: confidence 0.05, ties shared → accuracy 0.05 → 0.
        let uni: Vec<(Dist, State)> = (1..=20).map(|k| (Dist::uniform(), s(k))).collect();
        assert!(ece(&uni).abs() < 1e-12);
    }
}
