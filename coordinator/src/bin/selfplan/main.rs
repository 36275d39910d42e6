//! `selfplan`: the command line. Parses the arguments and dispatches to the commands
//! (`commands.rs`, `study.rs`) and to the library (`compare`, `serve`, `agent`, `probe`).
//!
//! Run under the name `selfplan-island` or `selfplan-sim-worker` (its `argv[0]`), the executable
//! is that process instead ([`selfplan_island::process`], [`selfplan_sim::process`]).
//!
//! Exit codes ([`Exit`]): 0 a verified plan reached the goal (or a listing succeeded); 1 the
//! search or the verified plan did not reach the goal; 2 bad input (scenario, robot or plan
//! file, flags, an output path that cannot be written); 3 an internal error.

use clap::{Parser, Subcommand};
use selfplan_coordinator::process::agent::{self, AgentArgs};
use selfplan_coordinator::process::probe::{self, ProbeArgs};
use selfplan_coordinator::process::serve;
use selfplan_coordinator::study::compare;
use selfplan_island::process::ISLAND_NAME;
use selfplan_proto::Exit;
use selfplan_sim::process::WORKER_NAME;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

mod commands;
mod physics;
mod study;

#[derive(Parser, Debug)]
#[command(
    name = "selfplan",
    version,
    about = "Self-planning for planetary robotic explorers (Farritor & Dubowsky)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// List the action-module inventory (the paper's Table 1).
    Inventory,
    /// Apply the filter hierarchy to a scenario and show what is removed and why.
    Filters { scenario: PathBuf },
    /// Search for a plan, verify it by re-simulation and write it as JSON.
    Plan(commands::PlanArgs),
    /// Re-plan from where the executed modules of an old plan leave the robot on a new
    /// scenario (the terrain it found), warm-started from the rest of the old plan.
    Replan(commands::ReplanArgs),
    /// Continue a search from its checkpoint (`plan --checkpoint FILE`).
    Resume(commands::ResumeArgs),
    /// A planning service over Zenoh: answers `selfplan/plan` and `selfplan/replan` queries.
    Serve(serve::ServeArgs),
    /// The look-ahead horizon: the size of every improvement of an island's best plan, as CSV
    /// and a histogram (the paper's Figure 7).
    Horizon(study::HorizonArgs),
    /// Search, find the best plan's repeated pattern (Rabin-Karp), make it a macro module, search
    /// again with it and compare (the paper's Figures 8 and 9).
    Learn(study::LearnArgs),
    /// Draw the robot going through a plan, side view (the paper's Figure 5), top view, frames.
    Show(study::ShowArgs),
    /// Write a plan's 3D viewer: DIR/index.html, one page that works offline.
    View(selfplan_coordinator::page::ViewArgs),
    /// Run other planners (random plans, hill climbing, beam search, the paper's GA) and the
    /// island GA on one scenario and budget, seed by seed; write the runs, a summary with
    /// confidence intervals and paired tests, and a plot.
    Compare(compare::CompareArgs),
    /// Serve one host of a run across hosts: wait for the coordinator (`plan --cluster`), run
    /// this host's islands and sim-workers, bridge them to the network.
    Agent(AgentArgs),
    /// Network probe (tests and benchmarks): try to join as an outsider, or measure latency.
    #[command(hide = true)]
    Probe(ProbeArgs),
    /// Write the scenario for other tools: `export mjcf` a MuJoCo model of the robot and terrain.
    Export {
        #[command(subcommand)]
        what: physics::ExportWhat,
    },
    /// Replay a plan in MuJoCo and say whether it held: DIR/physics.json and a summary (exit 0
    /// held, 1 not held, 2 bad input).
    Physics(Box<physics::PhysicsArgs>),
    /// Write a seeded synthetic elevation map as an ESRI ASCII grid (`rocks`, `dem`).
    Terrain(selfplan_coordinator::study::worlds::TerrainArgs),
    /// Re-simulate a plan file against a scenario.
    Verify {
        scenario: PathBuf,
        plan: PathBuf,
        /// Also print the executed plan expanded to primitive modules (macros replaced).
        #[arg(long)]
        expand: bool,
        /// Write one JSON line per checked phase of every executed module (lift, swing, place,
        /// end) with the figures that make it safe; the last line says why the run stopped.
        #[arg(long, value_name = "FILE.jsonl")]
        trace: Option<PathBuf>,
    },
}

fn main() -> ExitCode {
    selfplan_child::init_logging();
    selfplan_child::survive_file_size_limit();
    let args: Vec<std::ffi::OsString> = std::env::args_os().collect();
    let called = args
        .first()
        .and_then(|a| Path::new(a).file_name())
        .and_then(|n| n.to_str())
        .unwrap_or("selfplan");
    match called {
        ISLAND_NAME => return selfplan_island::process::main(args),
        WORKER_NAME => return selfplan_sim::process::main(args),
        _ => {}
    }
    let cli = match Cli::try_parse_from(args) {
        Ok(c) => c,
        Err(e) => return selfplan_child::parse_failed(&e).into(),
    };
    let result = match cli.command {
        Command::Inventory => commands::inventory(),
        Command::Filters { scenario } => commands::filters(&scenario),
        Command::Plan(args) => commands::plan(&args),
        Command::Replan(args) => commands::replan(&args),
        Command::Resume(args) => commands::resume(&args),
        Command::Serve(args) => serve::serve(&args, &commands::interrupt()).map_err(Into::into),
        Command::Horizon(a) => study::horizon(&a),
        Command::Learn(a) => study::learn(&a),
        Command::Show(a) => study::show(&a),
        Command::View(a) => study::view(&a),
        Command::Compare(a) => compare::compare(&a, &commands::interrupt()).map_err(Into::into),
        Command::Agent(a) => agent::agent(&a, &commands::interrupt())
            .map(|()| Exit::Success)
            .map_err(Into::into),
        Command::Probe(a) => probe::probe(&a).map(|()| Exit::Success).map_err(Into::into),
        Command::Export { what } => physics::export(&what),
        Command::Physics(a) => physics::physics(&a),
        Command::Terrain(a) => study::terrain(&a),
        Command::Verify {
            scenario,
            plan,
            expand,
            trace,
        } => commands::verify(&scenario, &plan, expand, trace.as_deref()),
    };
    match result {
        Ok(exit) => exit.into(),
        Err(f) => {
            selfplan_coordinator::errln!("selfplan: error: {:#}", f.error);
            f.exit.into()
        }
    }
}
