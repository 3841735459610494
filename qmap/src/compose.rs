//! `compose` (being written).
