//! `estimate` (being written).
