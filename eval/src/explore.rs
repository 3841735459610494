//! `explore` (being written).
