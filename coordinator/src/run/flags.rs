//! [`SearchFlags`], the command line's flags of a search (shared by `plan`, `replan`,
//! `horizon`, `learn` and, for the keys a request may set, the service), with their defaults
//! written once, in the clap attributes ([`SearchFlags::default`] parses an empty command line).
//! The flags are checked and turned into plain settings by [`crate::run::plan::resolve`].

use selfplan_sim::IncrementalSpec;
use std::path::PathBuf;

/// How a search runs: islands, migration, processes. Shared by `plan`, `horizon` and `learn`.
#[derive(clap::Args, Debug, Clone, PartialEq)]
pub struct SearchFlags {
    /// Number of islands (populations, one process each); default from the scenario's
    /// [islands] count.
    #[arg(long)]
    pub islands: Option<u32>,
    /// Evaluations the search may spend, all islands together; default: the scenario's
    /// [stop] max_evaluations (its other stop rules still apply).
    #[arg(long, value_name = "N")]
    pub max_evaluations: Option<u64>,
    /// Migration topology: ring, full, or edges (with --edges); default from the scenario.
    #[arg(long)]
    pub topology: Option<String>,
    /// Directed migration edges for --topology edges, as FROM-TO pairs: 0-1,1-2,2-0.
    #[arg(long)]
    pub edges: Option<String>,
    /// Generations between migrations; default from the scenario.
    #[arg(long)]
    pub migration_interval: Option<u64>,
    /// Migrants each island sends each neighbour; default from the scenario.
    #[arg(long)]
    pub migrants: Option<usize>,
    /// Sim-worker processes; default: the machine's cores.
    #[arg(long)]
    pub workers: Option<u32>,
    /// Asynchronous migration (no generation barriers): more throughput, results depend on
    /// scheduling. Default: deterministic.
    #[arg(long = "async")]
    pub asynchronous: bool,
    /// Run every island in this process, evaluating on --threads threads (no iceoryx2).
    #[arg(long)]
    pub in_process: bool,
    /// Evaluation threads of --in-process; default: the machine's cores.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Name of the run (its iceoryx2 services are selfplan/<run>/...); default: unique.
    #[arg(long)]
    pub run: Option<String>,
    /// Directory where each island writes island-<n>.jsonl: migrants sent and received,
    /// progress, worker faults.
    #[arg(long)]
    pub log: Option<PathBuf>,
    /// Seconds a sim-worker may hold plans without answering before they go to the others.
    #[arg(long, default_value_t = DEFAULT_WORKER_DEADLINE_S)]
    pub worker_deadline: f64,
    /// Seconds an island may stay silent (no report) before the run says it waits for it;
    /// given, an island silent this long is given up as lost (a SIGSTOPped or hung island).
    /// Default: waited for (and reported every 10 s).
    #[arg(long)]
    pub island_deadline: Option<f64>,
    /// Lost attempts after which a plan is quarantined with the worst fitness.
    #[arg(long, default_value_t = DEFAULT_MAX_TRIES)]
    pub max_tries: u32,
    /// Simulate every plan from the start: no resuming from the states of a parent's prefix
    /// (incremental evaluation, the default). The same plans, slower; for comparison.
    #[arg(long)]
    pub full_simulation: bool,
    /// Check every resumed result against a simulation from the start (a debugging aid, as slow
    /// as --full-simulation); a mismatch is logged as an error and the full result used.
    #[arg(long)]
    pub check_incremental: bool,
    /// Memory for kept states per sim-worker (and in-process evaluator), MiB.
    #[arg(long, value_name = "MIB", default_value_t = DEFAULT_STATE_MIB)]
    pub state_memory: u64,
    /// Fault injection for tests: sim-workers abort on plans whose hash is a multiple of N.
    #[arg(long, hide = true)]
    pub fault_crash_modulo: Option<u64>,
    /// No progress display.
    #[arg(long)]
    pub quiet: bool,
    /// Run across the hosts of this run file (TOML); this host must be its first. Islands and
    /// sim-workers per host come from the file.
    #[arg(long, value_name = "RUN.toml")]
    pub cluster: Option<PathBuf>,
    /// Write the whole search state to this file every --checkpoint-every generations
    /// (atomically: a crash leaves the previous checkpoint or the new one, whole);
    /// `selfplan resume FILE` continues the search from it.
    #[arg(long, value_name = "FILE")]
    pub checkpoint: Option<PathBuf>,
    /// Generations between checkpoints; with several islands, a multiple of the migration
    /// interval (checkpoints are taken at migration barriers).
    #[arg(long, value_name = "G", default_value_t = DEFAULT_CHECKPOINT_EVERY)]
    pub checkpoint_every: u64,
    /// Write the search's progress as JSON lines to FILE (`-`: standard output): a start
    /// event, progress at a fixed interval and at each improvement, migration counts, faults,
    /// and an end event with the plan file's figures.
    #[arg(long, value_name = "FILE")]
    pub progress: Option<PathBuf>,
    /// One line per island in the live view however many there are (more than 8 fold into a
    /// min / median / max summary otherwise).
    #[arg(long)]
    pub islands_view: bool,
}

/// The defaults of the flags that have one, written once: the clap attributes use them, and
/// so do the service's requests and the supervisor's deadlines.
pub const DEFAULT_WORKER_DEADLINE_S: f64 = 10.0;
pub const DEFAULT_MAX_TRIES: u32 = 3;
pub const DEFAULT_STATE_MIB: u64 = 64;
pub const DEFAULT_CHECKPOINT_EVERY: u64 = 100;

impl Default for SearchFlags {
    /// The command line's defaults: an empty command line parsed.
    fn default() -> Self {
        #[derive(clap::Parser)]
        struct Empty {
            #[command(flatten)]
            flags: SearchFlags,
        }
        <Empty as clap::Parser>::parse_from(["selfplan"]).flags
    }
}

impl SearchFlags {
    /// How processes evaluate, as the flags say.
    pub fn incremental(&self) -> IncrementalSpec {
        IncrementalSpec {
            enabled: !self.full_simulation,
            bound: usize::try_from(self.state_memory.saturating_mul(1 << 20)).unwrap_or(usize::MAX),
            check: self.check_incremental,
            ..IncrementalSpec::default()
        }
    }
}
