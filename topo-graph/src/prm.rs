//! `prm` (being written).
