//! # eval — simulator, worlds, exploration runs, baselines and reports
//!
//! - [`world`]: the JSON world format of `docs/cli.md` (bounds as walls, polygonal
//!   obstacles, cylindrical landmarks, start pose, robot and sensor), validated so that
//!   every error names its field; built-in worlds `arena` (default), `office`, `field`.
//! - [`worldgen`]: seeded generated worlds (`maze`, `rooms`, `loop`, `corridor`,
//!   `clutter`, `open`), connected by construction and checked; `gen:KIND:SEED[:SIZE]`
//!   names one wherever a world is loaded. [`reach`]: which landmarks a disc robot can
//!   drive to see (configuration-space flood fill plus line of sight), for scoring.
//! - [`sim`]: a unicycle disc robot advanced by a fixed tick to the exact arc end point
//!   along its chord (so the swept disc is a capsule and collision tests are exact),
//!   odometry whose error variance grows linearly with distance and rotation, a bearing
//!   camera (field of view, range, occlusion by a ray cast to the landmark's centre,
//!   Gaussian azimuth noise, and a Gaussian range per landmark unless `camera_range` is
//!   off: a depth camera) and a range scanner, all seeded (`ChaCha8Rng`).
//! - [`geom`]: independent exact planar geometry used to validate worlds and to audit
//!   trajectories for collisions.
//! - [`explore`]: the simulator as a host of the exploration core
//!   (`planner::explorer::Explorer`), which closes the loop — odometry, detections and
//!   scans → EKF belief (`planner::belief`) → keyframe views pooled per canonical
//!   triplet, a spread-out subset of them solved jointly (azimuths, ranges and the
//!   filter's keyframe poses as priors) with its Laplace posterior (`qmap::qualmap`,
//!   `qmap::refine::refine_triplet_posed`) and greedy composition to unseen triplets
//!   (`qmap::graph`) → obstacle surfaces from scans (`topo_graph::surfaces`) and a
//!   coverage grid (`topo_graph::coverage`) → a [`explore::Policy`] decision (`nbv` =
//!   `planner::nbv`; `frontier`; `random`) → PRM path (`topo_graph::prm`) → regulated
//!   pure pursuit (`planner::pursuit`) guarded by a reactive scan check → simulator. The
//!   host scores the map against the truth through an observer; the core never sees it.
//! - [`record`]: `run.json` and scoring on canonical triplets (a < b < c, AB:C) against
//!   the truth `qmap::edc::classify` of the world's landmark centres; [`plot`]: the map
//!   picture (SVG, text-free PNG) and the benchmark plot; [`mod@bench`]: policies × worlds ×
//!   seeds in parallel.
//!
//! ```
//! use eval::sim::{Command, Sim, SimParams, audit_collisions};
//! use eval::world::World;
//!
//! let world = World::default_world();
//! let mut sim = Sim::new(&world, SimParams::default(), 7).unwrap();
//! for _ in 0..10 {
//!     sim.step(Command { v: 0.3, omega: 0.1 });
//! }
//! let seen = sim.observe_landmarks();
//! assert!(!seen.is_empty());
//! assert_eq!(sim.trajectory().len(), 11);
//! assert_eq!(audit_collisions(&world, sim.trajectory()).len(), sim.collisions());
//! ```

pub mod bench;
pub mod error;
pub mod explore;
pub mod geom;
pub mod mapserver;
pub mod mrclam;
pub mod params;
pub mod plot;
pub mod reach;
pub mod record;
pub mod scale;
pub mod sim;
pub mod world;
pub mod worldgen;
