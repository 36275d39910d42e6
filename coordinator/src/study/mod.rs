//! Studies beside a search: the baseline planners of `compare`, the statistics that compare
//! them, and the comparison itself. The planners are pure (no I/O, no clock); the comparison
//! writes its CSV files and plot.

#[cfg(feature = "pictures")]
pub mod compare;
pub mod planners;
pub mod stats;
