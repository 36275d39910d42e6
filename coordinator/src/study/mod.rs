//! Studies beside a search: the baseline planners of `compare`, the statistics that compare
//! them, the comparison itself, and what `learn` mines from a search (macro modules). The
//! planners and the mining are pure (no I/O, no clock); the comparison writes its CSV files
//! and plot.

#[cfg(feature = "pictures")]
pub mod compare;
pub mod learn;
pub mod planners;
pub mod stats;
pub mod worlds;
