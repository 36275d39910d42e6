//! `selfplan`: the command line. Thin wiring of the libraries to files, processes and the
//! terminal.
//!
//! Run under the name `selfplan-island` or `selfplan-sim-worker` (its `argv[0]`), the executable is
//! that process instead (see `island_node.rs`, `worker_node.rs`).
//!
//! Exit codes: 0 a verified plan reached the goal (or a listing succeeded); 1 the search or the
//! verified plan did not reach the goal; 2 bad input (scenario, robot or plan file, flags, an
//! output path that cannot be written); 3 an internal error.

use anyhow::Context as _;
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use selfplan_coordinator::planfile::ScenarioRef;
use selfplan_coordinator::{
    Faults, PlanFile, Scenario, ThreadedEvaluator, apply_filters, read_plan_ids,
};
use selfplan_island::{Control, Member, SearchSpec, StopReason, run_search};
use selfplan_proto::{Evaluation, Inventory, ModuleId};
use selfplan_sim::Simulator;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

mod agent;
mod bridge;
mod cluster;
mod host;
mod island_node;
mod logging;
mod net;
mod probe;
mod process;
mod study;
mod worker_node;

/// The names under which this executable runs the island and sim-worker processes (the
/// coordinator starts itself under them, so the three always come from one build).
const ISLAND_NAME: &str = "selfplan-island";
const WORKER_NAME: &str = "selfplan-sim-worker";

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
    Plan(PlanArgs),
    /// The look-ahead horizon: the size of every improvement of an island's best plan, as CSV
    /// and a histogram (the paper's Figure 7).
    Horizon(study::HorizonArgs),
    /// Search, find the best plan's repeated pattern (Rabin-Karp), make it a macro module, search
    /// again with it and compare (the paper's Figures 8 and 9).
    Learn(study::LearnArgs),
    /// Draw the robot going through a plan, side view (the paper's Figure 5).
    Show(study::ShowArgs),
    /// Serve one host of a run across hosts: wait for the coordinator (`plan --cluster`), run
    /// this host's islands and sim-workers, bridge them to the network.
    Agent(agent::AgentArgs),
    /// Network probe (tests and benchmarks): try to join as an outsider, or measure latency.
    #[command(hide = true)]
    Probe(probe::ProbeArgs),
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

#[derive(clap::Args, Debug)]
struct PlanArgs {
    /// Scenario file; omitted, the built-in 5 in step (scenarios/step-5in.toml).
    scenario: Option<PathBuf>,
    /// Master seed; every random stream derives from it.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Where to write the plan.
    #[arg(long, default_value = "plan.json")]
    out: PathBuf,
    #[command(flatten)]
    flags: RunFlags,
}

/// How a search runs: islands, migration, processes. Shared by `plan`, `horizon` and `learn`.
#[derive(clap::Args, Debug, Clone)]
pub(crate) struct RunFlags {
    /// Number of islands (populations, one process each); default from the scenario's
    /// [islands] count.
    #[arg(long)]
    islands: Option<u32>,
    /// Migration topology: ring, full, or edges (with --edges); default from the scenario.
    #[arg(long)]
    topology: Option<String>,
    /// Directed migration edges for --topology edges, as FROM-TO pairs: 0-1,1-2,2-0.
    #[arg(long)]
    edges: Option<String>,
    /// Generations between migrations; default from the scenario.
    #[arg(long)]
    migration_interval: Option<u64>,
    /// Migrants each island sends each neighbour; default from the scenario.
    #[arg(long)]
    migrants: Option<usize>,
    /// Sim-worker processes; default: the machine's cores.
    #[arg(long)]
    workers: Option<u32>,
    /// Asynchronous migration (no generation barriers): more throughput, results depend on
    /// scheduling. Default: deterministic.
    #[arg(long = "async")]
    asynchronous: bool,
    /// Run every island in this process, evaluating on --threads threads (no iceoryx2).
    #[arg(long)]
    in_process: bool,
    /// Evaluation threads of --in-process; default: the machine's cores.
    #[arg(long)]
    threads: Option<usize>,
    /// Name of the run (its iceoryx2 services are selfplan/<run>/...); default: unique.
    #[arg(long)]
    run: Option<String>,
    /// Directory where each island writes island-<n>.jsonl: migrants sent and received,
    /// progress, worker faults.
    #[arg(long)]
    log: Option<PathBuf>,
    /// Seconds a sim-worker may hold plans without answering before they go to the others.
    #[arg(long, default_value_t = 10.0)]
    worker_deadline: f64,
    /// Lost attempts after which a plan is quarantined with the worst fitness.
    #[arg(long, default_value_t = 3)]
    max_tries: u32,
    /// Fault injection for tests: sim-workers abort on plans whose hash is a multiple of N.
    #[arg(long, hide = true)]
    fault_crash_modulo: Option<u64>,
    /// No progress display.
    #[arg(long)]
    quiet: bool,
    /// Run across the hosts of this run file (TOML); this host must be its first. Islands and
    /// sim-workers per host come from the file.
    #[arg(long, value_name = "RUN.toml")]
    cluster: Option<PathBuf>,
}

/// An error with its exit code.
pub(crate) struct Failure {
    pub(crate) code: u8,
    pub(crate) error: anyhow::Error,
}

pub(crate) fn bad_input(e: impl Into<anyhow::Error>) -> Failure {
    Failure {
        code: 2,
        error: e.into(),
    }
}

fn main() -> ExitCode {
    logging::init();
    let args: Vec<std::ffi::OsString> = std::env::args_os().collect();
    let called = args
        .first()
        .and_then(|a| Path::new(a).file_name())
        .and_then(|n| n.to_str())
        .unwrap_or("selfplan");
    match called {
        ISLAND_NAME => return island_node::main(args),
        WORKER_NAME => return worker_node::main(args),
        _ => {}
    }
    let cli = match Cli::try_parse_from(args) {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return ExitCode::from(if e.use_stderr() { 2 } else { 0 });
        }
    };
    let result = match cli.command {
        Command::Inventory => inventory(),
        Command::Filters { scenario } => filters(&scenario),
        Command::Plan(args) => plan(&args),
        Command::Horizon(a) => study::horizon(&a),
        Command::Learn(a) => study::learn(&a),
        Command::Show(a) => study::show(&a),
        Command::Agent(a) => {
            let interrupted = Arc::new(AtomicBool::new(false));
            install_interrupt(&interrupted);
            agent::agent(&a, &interrupted)
        }
        Command::Probe(a) => probe::probe(&a),
        Command::Verify {
            scenario,
            plan,
            expand,
            trace,
        } => verify(&scenario, &plan, expand, trace.as_deref()),
    };
    match result {
        Ok(code) => ExitCode::from(code),
        Err(f) => {
            eprintln!("selfplan: error: {:#}", f.error);
            ExitCode::from(f.code)
        }
    }
}

fn inventory() -> Result<u8, Failure> {
    let inv = Inventory::paper();
    println!("{:<6} {:<38} {:<28} used by", "id", "description", "needs");
    for m in inv.iter() {
        let needs: Vec<String> = m.needs.iter().map(ToString::to_string).collect();
        let uses = match &m.uses {
            selfplan_proto::Uses::Tasks(k) => {
                k.iter().map(|k| k.name()).collect::<Vec<_>>().join(", ")
            }
            selfplan_proto::Uses::LimbRole(n) => {
                format!("locomotion if limb {n} is a leg, manipulation if a manipulator")
            }
        };
        let needs = if needs.is_empty() {
            "-".to_string()
        } else {
            needs.join(", ")
        };
        println!(
            "{:<6} {:<38} {:<28} {}",
            m.id.to_string(),
            m.description,
            needs,
            uses
        );
    }
    println!("{} modules", inv.len());
    Ok(0)
}

fn load(path: &Path) -> Result<Scenario, Failure> {
    Scenario::load(path).map_err(bad_input)
}

fn filters(path: &Path) -> Result<u8, Failure> {
    let sc = load(path)?;
    let inv = sc.inventory();
    let report = apply_filters(&inv, &sc.task, &sc.robot);
    println!(
        "scenario {} ({}), robot {}",
        sc.name,
        path.display(),
        sc.robot.name
    );
    println!("{} modules in the inventory; removed:", inv.len());
    println!(
        "{:<6} {:<38} {:<8} {:<16} reason",
        "id", "description", "level", "filter"
    );
    for r in &report.removed {
        println!(
            "{:<6} {:<38} {:<8} {:<16} {}",
            r.id.to_string(),
            r.description,
            r.level.name(),
            r.filter,
            r.reason
        );
    }
    println!("{} removed", report.removed.len());
    let ids: Vec<String> = report
        .reduced
        .ids()
        .iter()
        .map(ToString::to_string)
        .collect();
    println!(
        "reduced inventory ({} modules): {}",
        report.reduced.len(),
        ids.join(" ")
    );
    Ok(0)
}

fn build_sim(sc: &Scenario, inv: &Inventory) -> Result<Simulator, Failure> {
    Simulator::new(sc.robot.clone(), sc.sim, &sc.steps, inv)
        .with_context(|| format!("{}: cannot start the simulation", sc.path.display()))
        .map_err(bad_input)
}

/// A scenario ready to search: its simulator and reduced inventory.
pub(crate) struct Prepared {
    pub(crate) sc: Scenario,
    pub(crate) sim: Simulator,
    pub(crate) genes: Vec<ModuleId>,
    pub(crate) inv: Inventory,
}

pub(crate) fn prepare(sc: Scenario) -> Result<Prepared, Failure> {
    let inv = sc.inventory();
    let sim = build_sim(&sc, &inv)?;
    let genes = apply_filters(&inv, &sc.task, &sc.robot).reduced.ids();
    Ok(Prepared {
        sc,
        sim,
        genes,
        inv,
    })
}

fn plan(args: &PlanArgs) -> Result<u8, Failure> {
    let started = Instant::now();
    let sc = match &args.scenario {
        Some(path) => load(path)?,
        None => Scenario::builtin().map_err(bad_input)?,
    };
    check_writable(&args.out)?;
    let interrupted = Arc::new(AtomicBool::new(false));
    install_interrupt(&interrupted);
    let Prepared { sc, sim, genes, .. } = prepare(sc)?;
    let outcome = search(
        &args.flags,
        &sc,
        &sim,
        genes.clone(),
        args.seed,
        &interrupted,
    )?;
    let islands = outcome.islands;
    let wall_seconds = started.elapsed().as_secs_f64();
    let Some(best) = outcome.best else {
        return Err(Failure {
            code: 3,
            error: anyhow::anyhow!("the search produced no plan"),
        });
    };
    // Never trust a fitness we did not just compute: re-simulate the best plan.
    let check = sim.evaluate(&best.plan);
    let verified = same_bits(&check, &best.eval);
    print_table(&best.plan, check.executed);
    print_figures(&check);
    println!(
        "search: {:?} after {} generations, {} evaluations ({} simulated) on {} island(s), {} ({} sim-workers), {:.1} s; re-simulation {}",
        outcome.reason,
        outcome.generations,
        outcome.evaluations,
        outcome.simulations,
        islands,
        outcome.mode,
        outcome.workers,
        wall_seconds,
        if verified { "matches" } else { "DIFFERS" }
    );
    if let Some(f) = &outcome.faults {
        println!(
            "migrants: {} sent, {} accepted, {} refused; faults: {} worker restart(s), {} plan(s) resent, {} quarantined, {} late result(s) dropped, {} undelivered, islands lost {:?}",
            f.migrants_sent,
            f.migrants_accepted,
            f.migrants_refused,
            f.workers_restarted,
            f.plans_retried,
            f.plans_quarantined,
            f.late_results,
            f.undelivered,
            f.islands_lost
        );
    }
    let file = PlanFile {
        scenario: ScenarioRef {
            name: sc.name.clone(),
            path: sc.path.display().to_string(),
            sha256: sc.sha256.clone(),
        },
        seed: args.seed,
        finished: outcome.reason != StopReason::Interrupted,
        stop_reason: format!("{:?}", outcome.reason).to_lowercase(),
        islands,
        reduced_inventory: genes.iter().map(|g| g.get()).collect(),
        plan: best.plan.iter().map(|g| g.get()).collect(),
        executed: check.executed,
        fitness: check.fitness,
        reached: check.reached,
        energy: check.energy,
        distance: check.distance,
        stop: check.stop.clone(),
        evaluations: outcome.evaluations,
        simulations: outcome.simulations,
        modules_simulated: outcome.modules,
        generations: outcome.generations,
        wall_seconds,
        verified,
        mode: outcome.mode,
        workers: outcome.workers,
        run: outcome.run,
        best_island: outcome.best_island,
        faults: outcome.faults,
    };
    write_json(&args.out, &file)?;
    println!("wrote {}", args.out.display());
    Ok(if check.reached && verified { 0 } else { 1 })
}

/// Runs one search on `sc` with `seed` as `flags` say: island processes, or in process.
fn search(
    flags: &RunFlags,
    sc: &Scenario,
    sim: &Simulator,
    genes: Vec<ModuleId>,
    seed: u64,
    interrupted: &Arc<AtomicBool>,
) -> Result<Outcome, Failure> {
    let started = Instant::now();
    let cluster = match &flags.cluster {
        Some(path) => {
            let rf = selfplan_coordinator::RunFile::load(path).map_err(bad_input)?;
            if flags.in_process {
                return Err(bad_input(anyhow::anyhow!(
                    "--cluster and --in-process: a run across hosts uses processes"
                )));
            }
            if flags.workers.is_some() {
                return Err(bad_input(anyhow::anyhow!(
                    "--workers with --cluster: each host's workers are set in {}",
                    path.display()
                )));
            }
            if let Some(n) = flags.islands
                && n != rf.islands()
            {
                return Err(bad_input(anyhow::anyhow!(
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
        .map(selfplan_coordinator::RunFile::islands)
        .or(flags.islands)
        .unwrap_or(sc.islands.count);
    if islands == 0 {
        return Err(bad_input(anyhow::anyhow!(
            "--islands 0: at least one island is needed"
        )));
    }
    let mut layout = sc.islands.clone();
    if let Some(t) = &flags.topology {
        layout.topology.clone_from(t);
    }
    if let Some(e) = &flags.edges {
        layout.edges = parse_edges(e).map_err(bad_input)?;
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
    let migration = layout.policy(islands).map_err(|(k, v, why)| {
        bad_input(anyhow::anyhow!("{}: {k} = {v}: {why}", sc.path.display()))
    })?;
    let spec = SearchSpec {
        seed,
        islands,
        ga: sc.ga,
        stop: sc.stop,
        migration,
        genes: genes.clone(),
    };
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let outcome = if flags.in_process {
        search_in_process(
            flags,
            &spec,
            sim,
            flags.threads.unwrap_or(cores),
            interrupted,
            started,
        )?
    } else {
        let workers = flags.workers.unwrap_or(u32::try_from(cores).unwrap_or(1));
        if workers == 0 {
            return Err(bad_input(anyhow::anyhow!(
                "--workers 0: at least one sim-worker is needed (or --in-process)"
            )));
        }
        if !(flags.worker_deadline.is_finite() && flags.worker_deadline > 0.0) {
            return Err(bad_input(anyhow::anyhow!(
                "--worker-deadline {}: must be a positive number of seconds",
                flags.worker_deadline
            )));
        }
        if let Some(dir) = &flags.log
            && !dir.is_dir()
        {
            return Err(bad_input(anyhow::anyhow!(
                "--log {}: not a directory",
                dir.display()
            )));
        }
        let run = match &flags.run {
            Some(r) if valid_run_name(r) => r.clone(),
            Some(r) => {
                return Err(bad_input(anyhow::anyhow!(
                    "--run {r:?}: use 1 to 64 letters, digits, '-' or '_'"
                )));
            }
            None => default_run_name(),
        };
        let opts = cluster::ClusterOptions {
            run,
            workers,
            deterministic: !flags.asynchronous,
            log_dir: flags.log.clone(),
            worker_deadline: std::time::Duration::from_secs_f64(flags.worker_deadline),
            max_tries: flags.max_tries.max(1),
            crash_modulo: flags.fault_crash_modulo,
            quiet: flags.quiet,
            wall_seconds: sc.stop.max_wall_seconds,
            cluster,
        };
        cluster::run_cluster(sc, &spec, &opts, interrupted)
            .map_err(|e| Failure { code: 3, error: e })?
    };
    Ok(outcome)
}

/// What either kind of search found.
struct Outcome {
    islands: u32,
    /// Best fitness over all islands after each generation (index 0: generation 1).
    history: Vec<f64>,
    /// Every improvement of an island's best plan: (island, generation, old, new).
    improvements: Vec<(u32, u64, Option<Member>, Member)>,
    /// (generation, evaluations) when a plan first reached the goal.
    first_success: Option<(u64, u64)>,
    best: Option<Member>,
    best_island: Option<u32>,
    reason: StopReason,
    generations: u64,
    evaluations: u64,
    simulations: u64,
    modules: u64,
    mode: String,
    workers: u32,
    run: Option<String>,
    faults: Option<Faults>,
}

/// Every island in this process, batches evaluated on `threads` threads.
fn search_in_process(
    args: &RunFlags,
    spec: &SearchSpec,
    sim: &Simulator,
    threads: usize,
    interrupted: &Arc<AtomicBool>,
    started: Instant,
) -> Result<Outcome, Failure> {
    let mut evaluator = ThreadedEvaluator::new(sim, threads);
    let bar = progress_bar(args.quiet, spec.stop.max_generations);
    let wall = spec.stop.max_wall_seconds;
    let mut last = (Instant::now(), 0u64);
    let mut history = Vec::new();
    let mut first_success = None;
    let result = run_search(spec, &mut evaluator, &mut |p| {
        history.push(p.best_fitness);
        if p.reached && first_success.is_none() {
            first_success = Some((p.generation, p.evaluations));
        }
        let now = Instant::now();
        let dt = now.duration_since(last.0).as_secs_f64();
        if dt >= 0.25 {
            let rate = (p.evaluations - last.1) as f64 / dt;
            bar.set_message(format!(
                "best {:.3}  evaluations {}  {:.0} evals/s",
                p.best_fitness, p.evaluations, rate
            ));
            last = (now, p.evaluations);
        }
        bar.set_position(p.generation);
        if interrupted.load(Ordering::SeqCst) {
            return Control::Stop(StopReason::Interrupted);
        }
        if wall.is_some_and(|w| started.elapsed().as_secs_f64() >= w) {
            return Control::Stop(StopReason::WallTime);
        }
        Control::Continue
    })
    .map_err(|e| Failure {
        code: 3,
        error: e.into(),
    })?;
    bar.finish_and_clear();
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
        modules: evaluator.modules,
        mode: "in-process".to_string(),
        workers: 0,
        run: None,
        faults: None,
    })
}

/// `0-1,1-2` as edges.
fn parse_edges(text: &str) -> anyhow::Result<Vec<[u32; 2]>> {
    text.split(',')
        .filter(|p| !p.trim().is_empty())
        .map(|p| {
            let (a, b) = p
                .trim()
                .split_once('-')
                .ok_or_else(|| anyhow::anyhow!("--edges {text}: {p:?} is not FROM-TO"))?;
            let n = |x: &str| {
                x.trim()
                    .parse::<u32>()
                    .map_err(|e| anyhow::anyhow!("--edges {text}: {x:?}: {e}"))
            };
            Ok([n(a)?, n(b)?])
        })
        .collect()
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

fn verify(
    scenario: &Path,
    plan_path: &Path,
    expand: bool,
    trace: Option<&Path>,
) -> Result<u8, Failure> {
    let sc = load(scenario)?;
    let inv = sc.inventory();
    let plan = read_plan_ids(plan_path, &inv).map_err(bad_input)?;
    let report = apply_filters(&inv, &sc.task, &sc.robot);
    let outside: Vec<String> = plan
        .iter()
        .filter(|id| !report.reduced.contains(**id))
        .map(ToString::to_string)
        .collect();
    if !outside.is_empty() {
        eprintln!(
            "selfplan: note: the plan uses modules outside the reduced inventory: {}",
            outside.join(" ")
        );
    }
    let sim = build_sim(&sc, &inv)?;
    if let Some(out) = trace {
        check_writable(out)?;
    }
    let e = sim.evaluate(&plan);
    if let Some(out) = trace {
        let (lines, traced) = selfplan_coordinator::trace::trace_plan(&sim, &plan);
        if !same_bits(&traced, &e) {
            return Err(Failure {
                code: 3,
                error: anyhow::anyhow!("the traced run differs from the evaluation"),
            });
        }
        let mut text = String::new();
        for l in &lines {
            let json = serde_json::to_string(l).map_err(|e| Failure {
                code: 3,
                error: e.into(),
            })?;
            text.push_str(&json);
            text.push('\n');
        }
        write_atomically(out, text.as_bytes())?;
        eprintln!(
            "selfplan: wrote {} trace lines to {}",
            lines.len(),
            out.display()
        );
    }
    print_table(&plan, e.executed);
    print_figures(&e);
    if expand {
        let shown = &plan[..(e.executed as usize).min(plan.len())];
        let primitive = inv.expand(shown);
        let ids: Vec<String> = primitive.iter().map(ToString::to_string).collect();
        println!(
            "executed prefix expanded to {} primitive modules: {}",
            primitive.len(),
            ids.join(" ")
        );
        for m in inv.macros() {
            let parts: Vec<String> = m.modules.iter().map(ToString::to_string).collect();
            println!("macro {} ({}): {}", m.id, m.name, parts.join(" "));
        }
    }
    Ok(if e.reached { 0 } else { 1 })
}

fn same_bits(a: &Evaluation, b: &Evaluation) -> bool {
    a.fitness.to_bits() == b.fitness.to_bits()
        && a.executed == b.executed
        && a.reached == b.reached
        && a.energy.to_bits() == b.energy.to_bits()
}

fn print_figures(e: &Evaluation) {
    println!(
        "executed {} modules; reached {}; fitness {:.4}; energy {:.2} J; distance to goal {:.4} m",
        e.executed, e.reached, e.fitness, e.energy, e.distance
    );
    if let Some(s) = &e.stop {
        println!(
            "stopped at module #{} ({}): {}: {}",
            s.module_index + 1,
            s.module,
            s.constraint,
            s.detail
        );
    }
}

/// The executed prefix in the form of the paper's Table 2: (script #, action #) pairs, four
/// pairs a row.
fn print_table(plan: &[ModuleId], executed: u32) {
    let shown = &plan[..(executed as usize).min(plan.len())];
    let rows = shown.len().div_ceil(4);
    println!(
        "{}",
        "script #  action #   ".repeat(4.min(shown.len().max(1)))
    );
    for r in 0..rows {
        let mut line = String::new();
        for c in 0..4 {
            let i = c * rows + r;
            if let Some(id) = shown.get(i) {
                line.push_str(&format!("{:>8}  {:>8}   ", i + 1, id.get()));
            }
        }
        println!("{}", line.trim_end());
    }
}

fn progress_bar(quiet: bool, generations: Option<u64>) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::with_draw_target(generations, ProgressDrawTarget::stderr());
    let style = ProgressStyle::with_template("{elapsed_precise} generation {pos}/{len} {wide_msg}")
        .unwrap_or_else(|_| ProgressStyle::default_bar());
    bar.set_style(style);
    bar
}

fn check_writable(out: &Path) -> Result<(), Failure> {
    let dir = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if !dir.is_dir() {
        return Err(bad_input(anyhow::anyhow!(
            "--out {}: directory {} does not exist",
            out.display(),
            dir.display()
        )));
    }
    Ok(())
}

fn write_json(out: &Path, file: &PlanFile) -> Result<(), Failure> {
    let text = serde_json::to_string_pretty(file).map_err(|e| Failure {
        code: 3,
        error: e.into(),
    })?;
    write_atomically(out, (text + "\n").as_bytes())
}

/// Writes beside the target and renames, so a reader never sees half a file.
fn write_atomically(out: &Path, bytes: &[u8]) -> Result<(), Failure> {
    let mut name = out.file_name().unwrap_or_default().to_os_string();
    name.push(".tmp");
    let tmp = out.with_file_name(name);
    std::fs::write(&tmp, bytes)
        .and_then(|()| std::fs::rename(&tmp, out))
        .with_context(|| format!("cannot write {}", out.display()))
        .map_err(bad_input)
}

fn install_interrupt(flag: &Arc<AtomicBool>) {
    let f = Arc::clone(flag);
    if let Err(e) = ctrlc::set_handler(move || f.store(true, Ordering::SeqCst)) {
        eprintln!("selfplan: warning: cannot handle SIGINT/SIGTERM: {e}");
    }
}
