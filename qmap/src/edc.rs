//! `edc` (being written).
