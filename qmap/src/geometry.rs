//! `geometry` (being written).
