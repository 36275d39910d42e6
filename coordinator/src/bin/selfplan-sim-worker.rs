//! `selfplan-sim-worker` on its own: the sim-worker process (`selfplan/worker_node.rs`), the same
//! code the coordinator runs under this name.

#[path = "selfplan/logging.rs"]
mod logging;
#[path = "selfplan/process.rs"]
mod process;
#[path = "selfplan/worker_node.rs"]
mod worker_node;

/// The name the process reports itself by.
const WORKER_NAME: &str = "selfplan-sim-worker";

fn main() -> std::process::ExitCode {
    logging::init();
    worker_node::main(std::env::args_os().collect())
}
