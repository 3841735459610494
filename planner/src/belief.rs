//! `belief` (being written).
