//! `dist` (being written).
