//! `nbv` (being written).
