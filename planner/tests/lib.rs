//! Integration tests of `planner` (one binary; one submodule per area).

mod belief;
mod nbv;
mod traits;
