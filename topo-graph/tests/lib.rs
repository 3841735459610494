//! Integration tests of `topo-graph` (one binary; one submodule per area).

mod collision;
