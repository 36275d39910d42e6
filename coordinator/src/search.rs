//! The search every command runs (`plan`, `horizon`, `learn`): a scenario prepared for search
//! (its simulator and reduced inventory), the flags that say how the search runs (islands,
//! migration, processes or in process, across hosts), and [`search`], which runs it and gives
//! an [`Outcome`]. What the user sees while it runs goes through a [`RunView`].

use crate::checkpoint::{Checkpoint, Saver};
use crate::cluster::{ClusterOptions, run_cluster};
use crate::planfile::ReplannedFrom;
use crate::run_error::RunError;
use crate::{RunFile, Scenario, ThreadedEvaluator, apply_filters};
use selfplan_island::{
    Control, GaError, Island, Member, Progress, SearchSpec, Start, StopReason, run_search_from,
};
use selfplan_proto::wire::Report;
use selfplan_proto::{Exit, Inventory, ModuleId, Plan};
use selfplan_sim::{IncrementalSpec, SimError, Simulator};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// How a search runs: islands, migration, processes. Shared by `plan`, `horizon` and `learn`.
#[derive(clap::Args, Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SearchFlags {
    /// Number of islands (populations, one process each); default from the scenario's
    /// [islands] count.
    #[arg(long)]
    pub islands: Option<u32>,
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
    #[arg(long, default_value_t = 10.0)]
    pub worker_deadline: f64,
    /// Seconds an island may stay silent (no report) before the run says it waits for it;
    /// given, an island silent this long is given up as lost (a SIGSTOPped or hung island).
    /// Default: waited for (and reported every 10 s).
    #[arg(long)]
    pub island_deadline: Option<f64>,
    /// Lost attempts after which a plan is quarantined with the worst fitness.
    #[arg(long, default_value_t = 3)]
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
    #[arg(long, value_name = "MIB", default_value_t = 64)]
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
    #[arg(long, value_name = "G", default_value_t = 100)]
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

/// Why a search could not run.
#[derive(Debug, thiserror::Error)]
pub enum SearchError {
    /// A flag or file that does not fit (exit 2).
    #[error("{0}")]
    BadInput(String),
    #[error("{}: cannot start the simulation", path.display())]
    Simulator {
        path: PathBuf,
        #[source]
        source: SimError,
    },
    #[error(transparent)]
    RunFile(#[from] crate::RunFileError),
    #[error(transparent)]
    Ga(#[from] GaError),
    #[error(transparent)]
    Run(#[from] RunError),
    /// A re-planning whose executed modules cannot run on the new scenario (exit 2).
    #[error("{label} --executed {k}: the robot cannot be where the plan says")]
    CannotBeThere {
        label: String,
        k: usize,
        #[source]
        source: SimError,
    },
    /// The search ended without a plan (exit 3).
    #[error("the search produced no plan")]
    NoPlan,
}

impl SearchError {
    /// The exit code this error means.
    pub fn exit(&self) -> Exit {
        match self {
            SearchError::BadInput(_)
            | SearchError::Simulator { .. }
            | SearchError::RunFile(_)
            | SearchError::CannotBeThere { .. } => Exit::BadInput,
            SearchError::Ga(_) | SearchError::NoPlan => Exit::Internal,
            SearchError::Run(e) => e.exit(),
        }
    }
}

fn bad(msg: String) -> SearchError {
    SearchError::BadInput(msg)
}

impl Default for SearchFlags {
    /// The command line's defaults.
    fn default() -> Self {
        SearchFlags {
            islands: None,
            topology: None,
            edges: None,
            migration_interval: None,
            migrants: None,
            workers: None,
            asynchronous: false,
            in_process: false,
            threads: None,
            run: None,
            log: None,
            worker_deadline: 10.0,
            island_deadline: None,
            max_tries: 3,
            fault_crash_modulo: None,
            full_simulation: false,
            check_incremental: false,
            state_memory: 64,
            quiet: false,
            cluster: None,
            checkpoint: None,
            checkpoint_every: 100,
            progress: None,
            islands_view: false,
        }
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

    /// Checks every flag against its range (crate::limits), before anything starts.
    pub fn check(&self, population: usize) -> Result<(), SearchError> {
        use crate::limits::*;
        let range = |flag: &str, v: u64, lo: u64, hi: u64| {
            if (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(bad(format!("--{flag} {v}: must be within [{lo}, {hi}]")))
            }
        };
        if let Some(n) = self.islands {
            range("islands", n.into(), 1, MAX_ISLANDS.into())?;
        }
        if let Some(n) = self.workers {
            range("workers", n.into(), 1, MAX_WORKERS.into())?;
        }
        if let Some(n) = self.threads {
            range("threads", n as u64, 1, MAX_THREADS as u64)?;
        }
        if let Some(n) = self.migrants {
            let most = MAX_MIGRANTS.min(population);
            if n > most {
                return Err(bad(format!(
                    "--migrants {n}: must be within [0, {most}] (at most the population, {population}, and {MAX_MIGRANTS})"
                )));
            }
        }
        if let Some(n) = self.migration_interval {
            range("migration-interval", n, 1, MAX_INTERVAL)?;
        }
        range("max-tries", self.max_tries.into(), 1, MAX_TRIES.into())?;
        range("state-memory", self.state_memory, 1, MAX_STATE_MIB)?;
        if let Some(m) = self.fault_crash_modulo {
            range("fault-crash-modulo", m, 1, u64::MAX)?;
        }
        let seconds = |flag: &str, s: f64| {
            if s.is_finite() && s > 0.0 && s <= MAX_DEADLINE_S {
                Ok(())
            } else {
                Err(bad(format!(
                    "--{flag} {s}: must be a number of seconds within (0, {MAX_DEADLINE_S}]"
                )))
            }
        };
        seconds("worker-deadline", self.worker_deadline)?;
        if let Some(s) = self.island_deadline {
            seconds("island-deadline", s)?;
        }
        Ok(())
    }
}

/// What the user sees while a search runs; the binary draws it on the terminal.
pub trait RunView {
    /// A line for the operator (a fault, a host lost, a start-up step).
    fn note(&mut self, msg: &str);
    /// Island processes: each island's latest report, and what the coordinator knows as of the
    /// generation every island has completed.
    fn islands(&mut self, latest: &[Option<Report>], summary: &crate::progress::Summary);
    /// In process: the lockstep search finished a generation.
    fn lockstep(&mut self, progress: &Progress);
    /// The search is over: clear what was drawn.
    fn finish(&mut self);
}

/// A view that shows nothing but notes, on stderr.
#[derive(Debug, Default)]
pub struct QuietView;

impl RunView for QuietView {
    fn note(&mut self, msg: &str) {
        eprintln!("selfplan: {msg}");
    }
    fn islands(&mut self, _: &[Option<Report>], _: &crate::progress::Summary) {}
    fn lockstep(&mut self, _: &Progress) {}
    fn finish(&mut self) {}
}

/// A scenario ready to search: its simulator and reduced inventory, and where the search
/// starts (from the start pose, or after modules the robot executed already).
#[derive(Debug)]
pub struct Prepared {
    pub sc: Scenario,
    /// The simulator, started after `prefix`.
    pub sim: Simulator,
    pub genes: Vec<ModuleId>,
    pub inv: Inventory,
    /// Modules the robot has executed already (`replan`): the search plans what follows them.
    pub prefix: Vec<ModuleId>,
    /// Plans that seed the first populations beside random ones (`replan`: the rest of the
    /// old plan).
    pub warm: Vec<Plan>,
}

/// The simulator of a scenario on `inv`.
pub fn build_sim(sc: &Scenario, inv: &Inventory) -> Result<Simulator, SearchError> {
    Simulator::new(sc.robot.clone(), sc.sim, &sc.steps, inv).map_err(|source| {
        SearchError::Simulator {
            path: sc.path.clone(),
            source,
        }
    })
}

/// Builds the simulator and applies the filter hierarchy.
pub fn prepare(sc: Scenario) -> Result<Prepared, SearchError> {
    prepare_after(sc, Vec::new(), Vec::new())
}

/// [`prepare`] for a robot that has executed `prefix` already (refused, exit 2, when a module
/// of it cannot run on this scenario), the search seeded with `warm` plans.
pub fn prepare_after(
    sc: Scenario,
    prefix: Vec<ModuleId>,
    warm: Vec<Plan>,
) -> Result<Prepared, SearchError> {
    let inv = sc.inventory();
    let sim = build_sim(&sc, &inv)?
        .started_after(&prefix)
        .map_err(|source| SearchError::Simulator {
            path: sc.path.clone(),
            source,
        })?;
    let genes = apply_filters(&inv, &sc.task, &sc.robot).reduced.ids();
    Ok(Prepared {
        sc,
        sim,
        genes,
        inv,
        prefix,
        warm,
    })
}

/// A re-planning on `sc` after the first `k` modules of `old` (named `label` in messages):
/// refused (exit 2) if `k` is past its end, if those modules reach the goal before their end, or
/// if one of them cannot run on `sc`'s terrain. The rest of `old` warm-starts the search.
pub fn prepare_replan(
    sc: Scenario,
    old: &[ModuleId],
    k: usize,
    label: &str,
) -> Result<Prepared, SearchError> {
    if k > old.len() {
        return Err(bad(format!(
            "--executed {k}: {label} has {} modules",
            old.len()
        )));
    }
    let (done, rest) = old.split_at(k);
    let at_goal = build_sim(&sc, &sc.inventory())?.evaluate(done);
    if at_goal.reached && (at_goal.executed as usize) < k {
        return Err(bad(format!(
            "--executed {k}: on {} the robot reaches the goal after module #{} of {label}: nothing is left to plan",
            sc.path.display(),
            at_goal.executed,
        )));
    }
    let warm = if rest.is_empty() {
        Vec::new()
    } else {
        vec![rest.to_vec()]
    };
    prepare_after(sc, done.to_vec(), warm).map_err(|e| match e {
        SearchError::Simulator {
            source: source @ SimError::PrefixStops { .. },
            ..
        } => SearchError::CannotBeThere {
            label: label.to_string(),
            k,
            source,
        },
        other => other,
    })
}

/// What either kind of search found.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub islands: u32,
    /// Best fitness over all islands after each generation (index 0: generation 1).
    pub history: Vec<f64>,
    /// Every improvement of an island's best plan: (island, generation, old, new).
    pub improvements: Vec<(u32, u64, Option<Member>, Member)>,
    /// (generation, evaluations) when a plan first reached the goal.
    pub first_success: Option<(u64, u64)>,
    pub best: Option<Member>,
    pub best_island: Option<u32>,
    pub reason: StopReason,
    pub generations: u64,
    pub evaluations: u64,
    pub simulations: u64,
    pub modules: u64,
    pub mode: String,
    pub workers: u32,
    pub run: Option<String>,
    pub faults: Option<crate::Faults>,
    pub incremental: crate::planfile::IncrementalFigures,
    /// When the first generation completed and when the stop was decided.
    pub first_generation: Option<Instant>,
    pub decided: Option<Instant>,
}

/// Runs one search on `p` with `seed` as `flags` say: island processes, or in process.
pub fn search(
    flags: &SearchFlags,
    p: &Prepared,
    seed: u64,
    interrupted: &Arc<AtomicBool>,
    view: &mut dyn RunView,
) -> Result<Outcome, SearchError> {
    search_resumable(flags, p, seed, &Resumable::default(), interrupted, view)
}

/// What a search writes into its checkpoints beside its state, and the checkpoint it resumes.
#[derive(Debug, Default)]
pub struct Resumable {
    /// Where the plan is to be written.
    pub out: PathBuf,
    /// The re-planning's origin, if it is one.
    pub replanned_from: Option<ReplannedFrom>,
    /// Continue this checkpoint instead of starting afresh.
    pub from: Option<Checkpoint>,
}

/// [`search`], saving checkpoints as `flags` say and continuing `res.from` if given.
pub fn search_resumable(
    flags: &SearchFlags,
    p: &Prepared,
    seed: u64,
    res: &Resumable,
    interrupted: &Arc<AtomicBool>,
    view: &mut dyn RunView,
) -> Result<Outcome, SearchError> {
    let started = Instant::now();
    let sc = &p.sc;
    flags.check(sc.ga.population)?;
    let cluster = match &flags.cluster {
        Some(path) => {
            let rf = RunFile::load(path)?;
            if flags.in_process {
                return Err(bad(
                    "--cluster and --in-process: a run across hosts uses processes".into(),
                ));
            }
            if flags.workers.is_some() {
                return Err(bad(format!(
                    "--workers with --cluster: each host's workers are set in {}",
                    path.display()
                )));
            }
            if let Some(n) = flags.islands
                && n != rf.islands()
            {
                return Err(bad(format!(
                    "--islands {n}: {} has {} islands over its hosts",
                    path.display(),
                    rf.islands()
                )));
            }
            Some(rf)
        }
        None => None,
    };
    let islands = cluster
        .as_ref()
        .map(RunFile::islands)
        .or(flags.islands)
        .unwrap_or(sc.islands.count);
    let mut layout = sc.islands.clone();
    if let Some(t) = &flags.topology {
        layout.topology.clone_from(t);
    }
    if let Some(e) = &flags.edges {
        layout.edges = parse_edges(e)?;
        if flags.topology.is_none() {
            layout.topology = "edges".into();
        }
    }
    if let Some(i) = flags.migration_interval {
        layout.interval = i;
    }
    if let Some(m) = flags.migrants {
        layout.migrants = m;
    }
    let migration = layout
        .policy(islands)
        .map_err(|(k, v, why)| bad(format!("{}: {k} = {v}: {why}", sc.path.display())))?;
    let spec = SearchSpec {
        seed,
        islands,
        ga: sc.ga,
        stop: sc.stop,
        migration,
        genes: p.genes.clone(),
        warm: p.warm.clone(),
    };
    if let Some(path) = &flags.checkpoint {
        if flags.checkpoint_every == 0 {
            return Err(bad(
                "--checkpoint-every 0: give at least 1 generation".into()
            ));
        }
        if islands > 1
            && !flags
                .checkpoint_every
                .is_multiple_of(spec.migration.interval)
        {
            return Err(bad(format!(
                "--checkpoint-every {}: checkpoints are taken at migration barriers, so it must be a multiple of the migration interval, {}",
                flags.checkpoint_every, spec.migration.interval
            )));
        }
        crate::files::check_writable(path).map_err(|e| bad(format!("--checkpoint: {e}")))?;
    }
    if let Some(ck) = &res.from
        && ck.search != spec
    {
        return Err(bad(format!(
            "the checkpoint's search (seed {}, {} islands, its GA, stop, migration and genes) is not the one these settings give (seed {seed}, {islands} islands)",
            ck.search.seed, ck.search.islands
        )));
    }
    // Paths absolute, so `resume` works from any directory.
    let absolute = |p: &std::path::Path| {
        std::fs::canonicalize(p).unwrap_or_else(|_| {
            std::env::current_dir().map_or_else(|_| p.to_path_buf(), |d| d.join(p))
        })
    };
    let saver = flags.checkpoint.as_ref().map(|path| Saver {
        path: absolute(path),
        every: flags.checkpoint_every,
        base: Checkpoint {
            scenario: absolute(&sc.path),
            scenario_sha256: sc.sha256.clone(),
            seed,
            out: absolute(&res.out),
            search: spec.clone(),
            flags: SearchFlags {
                checkpoint: Some(absolute(path)),
                ..flags.clone()
            },
            prefix: p.prefix.clone(),
            replanned_from: res.replanned_from.clone(),
            generation: 0,
            islands: Vec::new(),
            history: Vec::new(),
            first_success: None,
            elapsed_s: 0.0,
        },
        before: res.from.as_ref().map_or(0.0, |c| c.elapsed_s),
    });
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    if flags.in_process {
        let threads = flags.threads.unwrap_or(cores);
        let inc = flags.incremental();
        return search_in_process(
            &spec,
            &p.sim,
            inc,
            threads,
            (saver.as_ref(), res.from.as_ref()),
            interrupted,
            started,
            view,
        );
    }

    let workers = flags.workers.unwrap_or(
        u32::try_from(cores)
            .unwrap_or(1)
            .min(crate::limits::MAX_WORKERS),
    );
    if let Some(dir) = &flags.log
        && !dir.is_dir()
    {
        return Err(bad(format!("--log {}: not a directory", dir.display())));
    }
    let run = match &flags.run {
        Some(r) if valid_run_name(r) => r.clone(),
        Some(r) => {
            return Err(bad(format!(
                "--run {r:?}: use 1 to 64 letters, digits, '-' or '_'"
            )));
        }
        None => default_run_name(),
    };
    let opts = ClusterOptions {
        run,
        workers,
        deterministic: !flags.asynchronous,
        log_dir: flags.log.clone(),
        worker_deadline: Duration::from_secs_f64(flags.worker_deadline),
        max_tries: flags.max_tries,
        island_deadline: flags.island_deadline.map(Duration::from_secs_f64),
        crash_modulo: flags.fault_crash_modulo,
        incremental: flags.incremental(),
        cluster,
        checkpoint: saver,
        resume: res.from.clone(),
    };
    Ok(run_cluster(p, &spec, &opts, interrupted, view)?)
}

/// Every island in this process, batches evaluated on `threads` threads; saved by `saving.0`,
/// continuing the checkpoint `saving.1`.
#[allow(clippy::too_many_arguments)]
fn search_in_process(
    spec: &SearchSpec,
    sim: &Simulator,
    incremental: IncrementalSpec,
    threads: usize,
    saving: (Option<&Saver>, Option<&Checkpoint>),
    interrupted: &Arc<AtomicBool>,
    started: Instant,
    view: &mut dyn RunView,
) -> Result<Outcome, SearchError> {
    let (saver, from) = saving;
    let mut evaluator = ThreadedEvaluator::new(sim, threads, incremental);
    let wall = spec.stop.max_wall_seconds;
    let history = std::cell::RefCell::new(from.map_or_else(Vec::new, |c| c.history.clone()));
    let first_success = std::cell::Cell::new(from.and_then(|c| c.first_success));
    let view = std::cell::RefCell::new(view);
    let mut first_generation = None;
    let start = match from {
        Some(c) => Start::Saved(c.islands.clone()),
        None => Start::Fresh,
    };
    let result = run_search_from(
        spec,
        start,
        &mut evaluator,
        &mut |p| {
            first_generation.get_or_insert_with(Instant::now);
            history.borrow_mut().push(p.best_fitness);
            if p.reached && first_success.get().is_none() {
                first_success.set(Some((p.generation, p.evaluations)));
            }
            view.borrow_mut().lockstep(p);
            if interrupted.load(Ordering::SeqCst) {
                return Control::Stop(StopReason::Interrupted);
            }
            if wall.is_some_and(|w| started.elapsed().as_secs_f64() >= w) {
                return Control::Stop(StopReason::WallTime);
            }
            Control::Continue
        },
        &mut |g, islands| {
            if let Some(s) = saver
                && s.due(g)
                && let Err(e) = s.save(
                    g,
                    islands,
                    &history.borrow(),
                    first_success.get(),
                    started.elapsed().as_secs_f64(),
                )
            {
                view.borrow_mut().note(&e);
            }
        },
    )?;
    let decided = Some(Instant::now());
    let view = view.into_inner();
    view.finish();
    let history = history.into_inner();
    let first_success = first_success.get();
    let improvements = result
        .islands
        .iter()
        .flat_map(|i| {
            i.improvements()
                .iter()
                .map(move |m| (i.id(), m.generation, m.old.clone(), m.new.clone()))
        })
        .collect();
    Ok(Outcome {
        islands: spec.islands,
        history,
        improvements,
        first_success,
        best: result.best,
        best_island: result.best_island,
        reason: result.reason,
        generations: result.generations,
        evaluations: result.evaluations,
        simulations: result.simulations,
        modules: result.islands.iter().map(Island::modules).sum(),
        mode: "in-process".to_string(),
        workers: 0,
        run: None,
        faults: None,
        incremental: evaluator.figures(),
        first_generation,
        decided,
    })
}

/// `0-1,1-2` as edges.
fn parse_edges(text: &str) -> Result<Vec<[u32; 2]>, SearchError> {
    let edges = text
        .split(',')
        .filter(|p| !p.trim().is_empty())
        .map(|p| {
            let (a, b) = p
                .trim()
                .split_once('-')
                .ok_or_else(|| bad(format!("--edges {text}: {p:?} is not FROM-TO")))?;
            let n = |x: &str| {
                x.trim()
                    .parse::<u32>()
                    .map_err(|e| bad(format!("--edges {text}: {x:?}: {e}")))
            };
            Ok([n(a)?, n(b)?])
        })
        .collect::<Result<Vec<_>, SearchError>>()?;
    if edges.is_empty() {
        return Err(bad(format!(
            "--edges {text:?}: no FROM-TO edge (give at least one, e.g. 0-1,1-0)"
        )));
    }
    Ok(edges)
}

fn valid_run_name(r: &str) -> bool {
    (1..=64).contains(&r.len())
        && r.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
}

/// A name no other run on this machine has: the process id and the start time.
fn default_run_name() -> String {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    format!("{}-{:x}", std::process::id(), nanos & 0xffff_ffff_ffff)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser as _;

    #[derive(clap::Parser)]
    struct Cli {
        #[command(flatten)]
        flags: SearchFlags,
    }

    #[test]
    fn the_default_flags_are_the_command_lines() {
        let parsed = Cli::parse_from(["selfplan"]).flags;
        assert_eq!(
            format!("{parsed:?}"),
            format!("{:?}", SearchFlags::default())
        );
        assert!(parsed.check(40).is_ok());
    }

    #[test]
    fn every_ranged_flag_is_refused_out_of_range_naming_the_flag() {
        let cases: [(&[&str], &str); 10] = [
            (&["--islands", "10000"], "--islands 10000"),
            (&["--islands", "0"], "--islands 0"),
            (&["--workers", "1000"], "--workers 1000"),
            (&["--migrants", "100000000"], "--migrants 100000000"),
            (&["--migration-interval", "0"], "--migration-interval 0"),
            (&["--worker-deadline", "1e300"], "--worker-deadline"),
            (&["--worker-deadline", "2e19"], "--worker-deadline"),
            (&["--worker-deadline=-1"], "--worker-deadline"),
            (&["--island-deadline", "0"], "--island-deadline"),
            (&["--max-tries", "0"], "--max-tries 0"),
        ];
        for (args, named) in cases {
            let argv = std::iter::once("selfplan").chain(args.iter().copied());
            let flags = Cli::try_parse_from(argv).expect("parses").flags;
            let e = flags.check(40).expect_err(named);
            assert!(matches!(e, SearchError::BadInput(_)), "{e}");
            assert!(e.to_string().contains(named), "{named}: {e}");
            assert_eq!(e.exit(), Exit::BadInput);
        }
        assert!(parse_edges("").is_err());
        assert!(parse_edges(",,,").is_err());
        assert_eq!(
            parse_edges("0-1, 1-0").expect("edges"),
            vec![[0, 1], [1, 0]]
        );
    }
}
