//! selfplan's coordinator library: scenario and robot files (loading, validation), the filter
//! hierarchy, in-process batch evaluation, the plan files the `selfplan` binary writes, and the
//! trace of a plan's every checked pose.

pub mod evaluate;
pub mod filters;
pub mod pictures;
pub mod planfile;
pub mod runfile;
pub mod scenario;
pub mod trace;
pub mod tracker;

pub use evaluate::ThreadedEvaluator;
pub use filters::{FilterLevel, FilterReport, Removal, apply_filters};
pub use planfile::{Faults, NetFaults, PlanFile, PlanFileError, read_plan_ids};
pub use runfile::{HostEntry, HostTls, RunFile, RunFileError};
pub use scenario::{Scenario, ScenarioError, TaskSpec, load_macros, load_robot, write_macros};
pub use tracker::{Reported, RunTracker, TrackError};
