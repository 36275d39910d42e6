//! [`SearchError`], why a search could not run, with the exit code each case means.

use selfplan_island::GaError;
use selfplan_proto::Exit;
use selfplan_sim::SimError;
use std::path::PathBuf;

/// Why a search could not run.
#[derive(Debug, thiserror::Error)]
pub enum SearchError {
    /// A flag or file that does not fit (exit 2).
    #[error("{0}")]
    BadInput(String),
    #[error("{}: cannot start the simulation", path.display())]
    Simulator {
        path: PathBuf,
        #[source]
        source: SimError,
    },
    #[error(transparent)]
    RunFile(#[from] crate::formats::runfile::RunFileError),
    #[error(transparent)]
    Ga(#[from] GaError),
    /// Running on processes failed (feature `process`).
    #[cfg(feature = "process")]
    #[error(transparent)]
    Run(#[from] crate::process::run_error::RunError),
    /// A re-planning whose executed modules cannot run on the new scenario (exit 2).
    #[error("{label} --executed {k}: the robot cannot be where the plan says")]
    CannotBeThere {
        label: String,
        k: usize,
        #[source]
        source: SimError,
    },
    /// The search ended without a plan (exit 3).
    #[error("the search produced no plan")]
    NoPlan,
}

impl SearchError {
    /// The exit code this error means.
    pub fn exit(&self) -> Exit {
        match self {
            SearchError::BadInput(_)
            | SearchError::Simulator { .. }
            | SearchError::RunFile(_)
            | SearchError::CannotBeThere { .. } => Exit::BadInput,
            SearchError::Ga(_) | SearchError::NoPlan => Exit::Internal,
            #[cfg(feature = "process")]
            SearchError::Run(e) => e.exit(),
        }
    }
}

pub(crate) fn bad(msg: String) -> SearchError {
    SearchError::BadInput(msg)
}
