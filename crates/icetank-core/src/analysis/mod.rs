//! Analysis of load histories: pure functions over slices (SPEC §2.10–2.12).

pub mod lindqvist;
pub mod scaling;
pub mod stats;
