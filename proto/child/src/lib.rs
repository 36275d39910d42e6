//! selfplan's child-process runtime: the contract between the coordinator and a child process
//! it starts (the island and sim-worker processes). The
//! command line (`--spec FILE` and the child's number), the spec the coordinator wrote
//! (postcard), the exit codes ([`Exit`]), the SIGINT/SIGTERM flag, the parent check and the
//! diagnostics every process writes to stderr.
//!
//! A child exits [`Exit::Success`] when shut down (or when its parent is gone),
//! [`Exit::BadInput`] for bad arguments or spec (the coordinator does not restart it: the same
//! spec would fail again), [`Exit::Internal`] for an iceoryx2 or internal error.

use selfplan_proto::Exit;
use serde::de::DeserializeOwned;
use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// The spec file could not be read or decoded.
#[derive(Debug, thiserror::Error)]
pub enum SpecError {
    #[error("cannot read {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: not a spec of this selfplan build: {source}")]
    Decode {
        path: PathBuf,
        source: postcard::Error,
    },
}

/// Parses `--spec FILE --<number_flag> N`, reads the spec and runs `run(spec, N)`; an error of
/// `run` is printed with its causes and exits [`Exit::Internal`].
pub fn child_main<S: DeserializeOwned, E: std::error::Error>(
    name: &'static str,
    about: &'static str,
    number_flag: &'static str,
    args: Vec<OsString>,
    run: impl FnOnce(S, u32) -> Result<(), E>,
) -> ExitCode {
    let cli = clap::Command::new(name)
        .about(about)
        .arg(
            clap::Arg::new("spec")
                .long("spec")
                .required(true)
                .value_parser(clap::value_parser!(PathBuf))
                .help("The spec the coordinator wrote (postcard)"),
        )
        .arg(
            clap::Arg::new(number_flag)
                .long(number_flag)
                .required(true)
                .value_parser(clap::value_parser!(u32))
                .help("This process's number"),
        );
    let matches = match cli.try_get_matches_from(args) {
        Ok(m) => m,
        Err(e) => return parse_failed(&e).into(),
    };
    let (Some(path), Some(&n)) = (
        matches.get_one::<PathBuf>("spec"),
        matches.get_one::<u32>(number_flag),
    ) else {
        eprintln!("{name}: error: --spec and --{number_flag} are required");
        return Exit::BadInput.into();
    };
    let spec = match read_spec::<S>(path) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{name}: error: {e}");
            return Exit::BadInput.into();
        }
    };
    match run(spec, n) {
        Ok(()) => Exit::Success.into(),
        Err(e) => {
            eprintln!("{name} {n}: error: {}", chain(&e));
            Exit::Internal.into()
        }
    }
}

/// Prints what the command-line parser said (an error, or `--help`, `--version`) and gives
/// the exit that goes with it: [`Exit::BadInput`] for an error, [`Exit::Success`] otherwise.
pub fn parse_failed(e: &clap::Error) -> Exit {
    let _ = e.print();
    if e.use_stderr() {
        Exit::BadInput
    } else {
        Exit::Success
    }
}

/// An error and its causes, `: `-separated (as `anyhow`'s `{:#}`).
pub fn chain(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        text.push_str(": ");
        text.push_str(&c.to_string());
        cause = c.source();
    }
    text
}

/// Reads and decodes a spec file.
pub fn read_spec<S: DeserializeOwned>(path: &Path) -> Result<S, SpecError> {
    let bytes = std::fs::read(path).map_err(|source| SpecError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    postcard::from_bytes(&bytes).map_err(|source| SpecError::Decode {
        path: path.to_path_buf(),
        source,
    })
}

/// SIGINT/SIGTERM could not be handled.
#[derive(Debug, thiserror::Error)]
#[error("cannot handle SIGINT/SIGTERM: {0}")]
pub struct SignalError(#[from] ctrlc::Error);

/// A flag that SIGINT or SIGTERM sets: the process finishes its step and exits cleanly.
pub fn termination_flag() -> Result<Arc<AtomicBool>, SignalError> {
    let flag = Arc::new(AtomicBool::new(false));
    let f = Arc::clone(&flag);
    ctrlc::set_handler(move || f.store(true, Ordering::SeqCst))?;
    Ok(flag)
}

/// Whether the process that started this one is gone (this one was re-parented).
pub fn parent_gone(parent: u32) -> bool {
    std::os::unix::process::parent_id() != parent
}

/// Makes a file-size limit (`ulimit -f`) an error rather than death: SIGXFSZ is caught (a
/// flag nobody reads), so a write past the limit fails with `EFBIG`, which the writers handle
/// like a full disk (the plan saved elsewhere, the message says where). Warns if it cannot.
pub fn survive_file_size_limit() {
    let caught = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    if let Err(e) = signal_hook::flag::register(signal_hook::consts::SIGXFSZ, caught) {
        eprintln!(
            "selfplan: warning: cannot catch SIGXFSZ (a write past ulimit -f would end the process): {e}"
        );
    }
}

/// Installs the diagnostics of every selfplan process: `tracing` to stderr, level from
/// `RUST_LOG` (default `warn`, and `error` for Zenoh, whose warnings are about settings chosen on
/// purpose: gossip off, peers accepted by certificate rather than by name). Call once, first
/// thing in `main`.
pub fn init_logging() {
    use std::io::IsTerminal as _;
    // Colour only for a person at a terminal who has not asked for none (NO_COLOR).
    let colour = std::io::stderr().is_terminal() && std::env::var_os("NO_COLOR").is_none();
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(colour)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| {
                tracing_subscriber::EnvFilter::new("warn,zenoh=error,zenoh_link_tls=error")
            }),
        )
        .init();
}
