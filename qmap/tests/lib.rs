//! Integration tests of `qmap` (one binary; one submodule per area).

mod dist;
mod edc;
mod compose;
mod propagate;
