//! `collision` (being written).
