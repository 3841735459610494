//! `plot` (being written).
