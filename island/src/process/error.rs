//! [`IslandError`]: why an island process stopped with an error.

use crate::GaError;
use selfplan_child::SignalError;
use selfplan_proto::services::IpcError;

/// Why an island process stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum IslandError {
    #[error("--island {id}: the run has {islands} islands")]
    NoSuchIsland { id: u32, islands: u32 },
    #[error(transparent)]
    Signal(#[from] SignalError),
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error(transparent)]
    Ga(#[from] GaError),
    #[error("cannot build the simulator that checks migrants")]
    Simulator(#[source] selfplan_sim::SimError),
    #[error("cannot write the island log {path}: {source}")]
    Log {
        path: std::path::PathBuf,
        source: std::io::Error,
    },
    #[error("cannot resume from {path}: {why}")]
    Resume {
        path: std::path::PathBuf,
        why: String,
    },
}
