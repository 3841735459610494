//! Integration tests of `eval` (one binary; one submodule per area).

mod sim;
mod world;
