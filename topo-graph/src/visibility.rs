//! `visibility` (being written).
