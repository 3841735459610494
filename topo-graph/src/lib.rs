//! # topo-graph — topological feature graph, collision checking, PRM
//!
//! (Crate documentation with the math and a runnable example is written with the modules.)

pub mod collision;
pub mod error;
pub mod path;
pub mod prm;
pub mod tfg;
pub mod visibility;

pub use collision::{DiscChecker, ObstacleSet, Point, RayHit, ShapeId, ValidityChecker, Vector};
pub use error::TopoError;
pub use path::Path;
