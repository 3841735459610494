//! `propagate` (being written).
