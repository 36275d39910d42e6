//! selfplan's coordinator: scenario and robot files (loading, validation), the filter
//! hierarchy, in-process batch evaluation, plan and run files, the trace of a plan's every
//! checked pose and the pictures; the search every command runs ([`search`]); and the processes
//! of a run: the supervisor's pure state machines ([`supervise`]), one host's processes
//! ([`host`]), the coordinator process ([`cluster`]), the agent of another host ([`agent`]), the
//! bridge between hosts ([`bridge`]) and the Zenoh links it uses ([`hostlinks`]); what a user
//! sees and asks for beside a search: the live view ([`view`]), the comparison with other
//! planners ([`compare`]) and the planning service ([`serve`]).

pub mod agent;
pub mod bridge;
pub mod checkpoint;
pub mod cluster;
pub mod compare;
pub mod evaluate;
pub mod files;
pub mod filters;
pub mod host;
pub mod hostlinks;
pub mod limits;
pub mod pictures;
pub mod planfile;
pub mod planners;
pub mod probe;
pub mod progress;
pub mod run_error;
pub mod rundir;
pub mod runfile;
pub mod runkey;
pub mod scenario;
pub mod search;
pub mod serve;
pub mod stats;
pub mod supervise;
pub mod trace;
pub mod tracker;
pub mod view;

pub use evaluate::ThreadedEvaluator;
pub use filters::{FilterLevel, FilterReport, Removal, apply_filters};
pub use planfile::{
    Faults, NetFaults, PlanFile, PlanFileError, ReadPlan, ReplannedFrom, read_plan, read_plan_ids,
};
pub use run_error::RunError;
pub use runfile::{HostEntry, HostMap, HostTls, RunFile, RunFileError};
pub use scenario::{Scenario, ScenarioError, TaskSpec, load_macros, load_robot, write_macros};
pub use search::{Outcome, Prepared, RunView, SearchError, SearchFlags, prepare, search};
pub use tracker::{Reported, RunTracker, TrackError};

/// An error and its sources, outermost first, joined by ": " (as `anyhow` shows `{:#}`): what
/// a reply or a log line says of an error.
pub fn error_chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut next = e.source();
    while let Some(cause) = next {
        s.push_str(": ");
        s.push_str(&cause.to_string());
        next = cause.source();
    }
    s
}
