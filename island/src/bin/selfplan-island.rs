//! `selfplan-island` on its own: the island process ([`selfplan_island::process`]), the same code
//! the `selfplan` executable runs under this name.

fn main() -> std::process::ExitCode {
    selfplan_child::init_logging();
    selfplan_island::process::main(std::env::args_os().collect())
}
