//! selfplan's coordinator, in rooms. The ground floor ([`run`]) is the vocabulary every layer
//! shares: the flags of a search and the plain settings they resolve to, a scenario prepared
//! for search, what a search found and why it could not run. Above it: the file formats
//! ([`formats`]), the pure decisions ([`decide`]: filters, the run tracker, the supervision
//! state machines, progress events), the studies beside a search ([`study`]: baseline
//! planners, statistics, the comparison), the search itself ([`search`]: the dispatcher and the
//! in-process search) and what a user sees ([`view`], [`pictures`], the 3D viewer page
//! [`page`]). The process side
//! ([`process`], feature `process`) runs the island and sim-worker processes, the agent of
//! another host, the bridge between hosts and the planning service.
//!
//! Without its features (`process`, `pictures`) the crate builds without iceoryx2, Zenoh,
//! tokio and plotters, and searches in process.

/// `println!` that never panics: with standard output closed, a reader gone, or past the
/// file-size limit (`ulimit -f`), the line is lost, not the run (nor the plan it is about to
/// save).
#[macro_export]
macro_rules! outln {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($t)*);
    }};
}

/// `eprintln!` that never panics, for the same reasons as [`outln!`].
#[macro_export]
macro_rules! errln {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($t)*);
    }};
}

pub mod decide;
pub mod formats;
pub mod limits;
pub mod page;
#[cfg(feature = "pictures")]
pub mod pictures;
#[cfg(feature = "process")]
pub mod process;
pub mod run;
pub mod search;
pub mod study;
pub mod view;

pub use decide::filters::{FilterLevel, FilterReport, Removal, apply_filters};
pub use decide::tracker::{Reported, RunTracker, TrackError};
pub use formats::planfile::{
    Faults, NetFaults, PlanFile, PlanFileError, ReadPlan, ReplannedFrom, read_plan, read_plan_ids,
};
pub use formats::runfile::{HostEntry, HostMap, HostTls, RunFile, RunFileError};
pub use formats::scenario::{
    Scenario, ScenarioError, TaskSpec, load_macros, load_robot, write_macros,
};
#[cfg(feature = "process")]
pub use process::run_error::RunError;
pub use run::error::SearchError;
pub use run::flags::SearchFlags;
pub use run::outcome::Outcome;
pub use run::plan::{RunPlan, resolve};
pub use run::prepared::{
    LibraryUse, Prepared, build_sim, prepare, prepare_after, prepare_replan, prepare_with_library,
    prepare_with_macros,
};
pub use run::view::{QuietView, RunView};
pub use search::evaluate::ThreadedEvaluator;
pub use search::{Resumable, search, search_resumable};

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
