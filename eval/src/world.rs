//! `world` (being written).
