//! `pursuit` (being written).
