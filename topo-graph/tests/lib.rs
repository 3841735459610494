//! Integration tests of `topo-graph` (one binary; one submodule per area).

mod collision;
mod prm_props;
mod prm_quality;
mod worlds;
