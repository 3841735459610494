//! # topo-graph — topological feature graph, exact collision checking, PRM
//!
//! * [`collision`]: an [`ObstacleSet`] of simple polygons (convex or not), circles
//!   (landmark cylinders), thin segments (TFG surfaces) and an optional bounds rectangle,
//!   indexed by a parry2d BVH. A disc of radius `r` at `c` collides when the distance from
//!   `c` to a surface is below `r`, when `c` is inside a polygon or circle, or outside the
//!   bounds. A disc sweeping the straight segment `a→b` collides exactly when the
//!   segment–segment distance to some edge is below `r` (point–segment distance below
//!   `r + ρ` for a circle of radius `ρ`) or `a` starts inside: no sampling along the
//!   motion, so no corner is ever cut. [`ValidityChecker`] is the small OMPL-style trait
//!   (state validity, clearance, motion validity) the planners take; [`DiscChecker`]
//!   implements it for a disc robot.
//! * [`prm`]: a persistent roadmap — uniform and bridge-test samples, k-nearest or PRM*
//!   (`k(n) = ⌈e·1.5·ln n⌉`, or radius `γ·(ln n/n)^{1/2}`) connections, lazy edge
//!   checking, A* on petgraph, exact shortcutting (line of sight, partial shortcuts,
//!   corner pulling), single-source cost maps for many goals, local repair when obstacles
//!   change.
//! * [`visibility`]: the reference optimum — shortest paths among the obstacles grown by
//!   the robot radius, with arcs replaced by circumscribed polygons (an upper bound within
//!   a fraction of a percent of the true optimum).
//! * [`tfg`]: the topological feature graph — features (landmarks, surface corners and
//!   discontinuities) as vertices, obstacle surfaces segmented from range scans (IEPF
//!   split-and-merge, total-least-squares fits) and merged across scans as edges,
//!   frontiers, and its size next to an occupancy grid's.
//!
//! ```
//! use topo_graph::collision::{DiscChecker, ObstacleSet, Point};
//! use topo_graph::prm::{Prm, PrmParams};
//!
//! // A 10 x 6 room with a wall from the floor to y = 4.5 in the middle.
//! let mut obstacles = ObstacleSet::new();
//! obstacles.set_bounds(0.0, 0.0, 10.0, 6.0).unwrap();
//! obstacles
//!     .add_polygon(&[
//!         Point::new(4.8, 0.0),
//!         Point::new(5.2, 0.0),
//!         Point::new(5.2, 4.5),
//!         Point::new(4.8, 4.5),
//!     ])
//!     .unwrap();
//! let robot = DiscChecker::new(&obstacles, 0.2).unwrap();
//! let mut prm = Prm::build(&robot, Point::new(0.0, 0.0), Point::new(10.0, 6.0),
//!                          PrmParams::default()).unwrap();
//! let (start, goal) = (Point::new(1.0, 1.0), Point::new(9.0, 1.0));
//! let path = prm.plan(&robot, start, goal).unwrap();
//! assert_eq!(path.points[0], start);
//! assert_eq!(*path.points.last().unwrap(), goal);
//! // every segment keeps the disc clear under exact geometry
//! assert!(path.points.windows(2).all(|w| obstacles.segment_clear(w[0], w[1], 0.2)));
//! // over the wall's top: at least twice the distance to the corner region
//! assert!(path.length > 2.0 * (4.0f64).hypot(3.7));
//! ```

pub mod collision;
pub mod coverage;
pub mod cspace;
pub mod error;
pub mod geom;
pub mod path;
pub mod prm;
pub mod scan;
pub mod surfaces;
pub mod tfg;
pub mod visibility;

pub use collision::{DiscChecker, ObstacleSet, Point, RayHit, ShapeId, ValidityChecker, Vector};
pub use error::TopoError;
pub use path::Path;
