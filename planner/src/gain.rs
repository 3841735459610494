//! `gain` (being written).
