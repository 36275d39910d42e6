//! What the island and sim-worker processes share: their command line (`--spec FILE` and their
//! number), reading the spec the coordinator wrote, the exit codes, and the SIGINT/SIGTERM flag.
//!
//! Exit codes of a child process: 0 shut down by the coordinator (or it went away); 2 bad
//! arguments or spec; 3 an iceoryx2 or internal error.

use anyhow::Context as _;
use serde::de::DeserializeOwned;
use std::ffi::OsString;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Parses `--spec FILE --<number_flag> N`, reads the spec and runs `run(spec, N)`.
pub fn child_main<S: DeserializeOwned>(
    name: &'static str,
    about: &'static str,
    number_flag: &'static str,
    args: Vec<OsString>,
    run: impl FnOnce(S, u32) -> anyhow::Result<()>,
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
        Err(e) => {
            let _ = e.print();
            return ExitCode::from(if e.use_stderr() { 2 } else { 0 });
        }
    };
    let (Some(path), Some(&n)) = (
        matches.get_one::<PathBuf>("spec"),
        matches.get_one::<u32>(number_flag),
    ) else {
        eprintln!("{name}: error: --spec and --{number_flag} are required");
        return ExitCode::from(2);
    };
    let spec = match read_spec::<S>(path) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{name}: error: {e:#}");
            return ExitCode::from(2);
        }
    };
    match run(spec, n) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{name} {n}: error: {e:#}");
            ExitCode::from(3)
        }
    }
}

fn read_spec<S: DeserializeOwned>(path: &PathBuf) -> anyhow::Result<S> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    postcard::from_bytes(&bytes)
        .with_context(|| format!("{}: not a spec of this selfplan build", path.display()))
}

/// A flag that SIGINT or SIGTERM sets: the process finishes its step and exits cleanly.
pub fn termination_flag() -> anyhow::Result<Arc<AtomicBool>> {
    let flag = Arc::new(AtomicBool::new(false));
    let f = Arc::clone(&flag);
    ctrlc::set_handler(move || f.store(true, Ordering::SeqCst))
        .context("cannot handle SIGINT/SIGTERM")?;
    Ok(flag)
}

/// Whether the process that started this one is gone (this one was re-parented).
pub fn parent_gone(parent: u32) -> bool {
    std::os::unix::process::parent_id() != parent
}
