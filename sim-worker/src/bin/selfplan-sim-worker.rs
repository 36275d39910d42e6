//! `selfplan-sim-worker` on its own: the sim-worker process ([`selfplan_sim::process`]), the same
//! code the `selfplan` executable runs under this name.

fn main() -> std::process::ExitCode {
    selfplan_child::init_logging();
    selfplan_sim::process::main(std::env::args_os().collect())
}
