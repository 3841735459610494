//! `tfg` (being written).
