//! `perm` (being written).
