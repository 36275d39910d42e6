//! The error of running a search on processes (one host's, or across hosts): starting,
//! watching and stopping them, and the links between hosts. One enum for the whole operation,
//! each variant with what was being done; [`RunError::exit`] says which exit code it means.

use selfplan_proto::Exit;
use selfplan_proto::services::IpcError;
use std::path::PathBuf;

/// Why a run on processes could not go on.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error("Zenoh {what}: {detail}")]
    Zenoh { what: String, detail: String },
    #[error("Zenoh configuration {key} = {value}: {detail}")]
    ZenohConfig {
        key: String,
        value: String,
        detail: String,
    },
    #[error("TLS {key}: {} is not a readable file", path.display())]
    Tls { key: &'static str, path: PathBuf },
    #[error("{what} {}: {source}", path.display())]
    Io {
        what: &'static str,
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot encode {what}: {source}")]
    Encode {
        what: &'static str,
        source: postcard::Error,
    },
    #[error("cannot start {what}: {source}")]
    Thread {
        what: &'static str,
        source: std::io::Error,
    },
    /// The run's processes or hosts did not come up, with the reason.
    #[error("{0}")]
    StartUp(String),
    /// Bad input found while starting (a run file's host, a name in use).
    #[error("{0}")]
    BadInput(String),
    #[error(transparent)]
    RunDir(#[from] crate::process::rundir::RunDirError),
    #[error(transparent)]
    RunKey(#[from] crate::formats::runkey::RunKeyError),
    /// The run does not fit this machine.
    #[error(transparent)]
    Limit(#[from] crate::limits::LimitError),
}

impl RunError {
    /// The exit code this error means.
    pub fn exit(&self) -> Exit {
        match self {
            RunError::ZenohConfig { .. }
            | RunError::Tls { .. }
            | RunError::BadInput(_)
            | RunError::RunKey(_)
            | RunError::Limit(_) => Exit::BadInput,
            RunError::RunDir(e) if e.is_bad_input() => Exit::BadInput,
            _ => Exit::Internal,
        }
    }
}

/// A Zenoh error while doing `what`.
pub(crate) fn zenoh(what: impl Into<String>) -> impl FnOnce(zenoh::Error) -> RunError {
    let what = what.into();
    move |e| RunError::Zenoh {
        what,
        detail: e.to_string(),
    }
}
