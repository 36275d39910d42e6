//! `selfplan-island` on its own: the island process (`selfplan/island_node.rs`), the same code
//! the coordinator runs under this name.

#[path = "selfplan/island_node.rs"]
mod island_node;
#[path = "selfplan/logging.rs"]
mod logging;
#[path = "selfplan/process.rs"]
mod process;

/// The name the process reports itself by.
const ISLAND_NAME: &str = "selfplan-island";

fn main() -> std::process::ExitCode {
    logging::init();
    island_node::main(std::env::args_os().collect())
}
