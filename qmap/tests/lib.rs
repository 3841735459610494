//! Integration tests of `qmap` (one binary; one submodule per area).

mod calibration;
mod compose;
mod dist;
mod edc;
mod estimate;
mod gold;
mod propagate;
