//! Integration tests of `planner` (one binary; one submodule per area).

mod belief;
mod explorer;
mod gain_vs_estimator;
mod nbv;
mod traits;
