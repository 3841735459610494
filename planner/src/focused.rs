//! `focused` (being written).
