//! `candidates` (being written).
