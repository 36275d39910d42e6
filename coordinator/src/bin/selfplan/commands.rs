//! The commands of `selfplan` that are not studies: `inventory`, `filters`, `plan`, `verify`;
//! the printing of a plan in the form of the paper's Table 2; the search as the commands run it
//! (with the terminal view); files written atomically; errors with their exit code.

use anyhow::Context as _;
use selfplan_coordinator::RunView as _;
use selfplan_coordinator::formats::files;
use selfplan_coordinator::formats::library::Library;
use selfplan_coordinator::run::plan::{Mode, RunPlan};
use selfplan_coordinator::view::EventView;
use selfplan_coordinator::{self as lib};
use selfplan_coordinator::{
    Outcome, PlanFile, Prepared, ReplannedFrom, Scenario, SearchError, SearchFlags, apply_filters,
    read_plan,
};
use selfplan_proto::{Evaluation, Exit, Inventory, ModuleId};
use selfplan_sim::Simulator;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// `selfplan plan`'s arguments.
#[derive(clap::Args, Debug)]
pub struct PlanArgs {
    /// Scenario file; omitted, the built-in 5 in step (scenarios/step-5in.toml).
    scenario: Option<PathBuf>,
    /// Master seed; every random stream derives from it.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Where to write the plan.
    #[arg(long, default_value = "plan.json")]
    out: PathBuf,
    /// A library of learned gaits and macros (`selfplan learn --library FILE` grows one): its
    /// best entries that suit the scenario join the inventory as macro modules and seed the
    /// first populations; the plan file spells them out as their modules.
    #[arg(long, value_name = "FILE")]
    library: Option<PathBuf>,
    /// Plan from where the robot stands instead of the scenario's start: a JSON file with
    /// `body_position` [x, y, z] and `body_rpy` [roll, pitch, yaw] of the body, `feet` (every
    /// leg's contact point [x, y, z], the robot file's order) and `energy` spent (joules,
    /// optional); checked like the scenario's start (exit 2 if the robot cannot stand so).
    #[arg(long, value_name = "FILE")]
    start_state: Option<PathBuf>,
    #[command(flatten)]
    flags: SearchFlags,
}

/// An error with its exit code.
pub struct Failure {
    pub exit: Exit,
    pub error: anyhow::Error,
}

pub fn bad_input(e: impl Into<anyhow::Error>) -> Failure {
    Failure {
        exit: Exit::BadInput,
        error: e.into(),
    }
}

pub fn internal(e: impl Into<anyhow::Error>) -> Failure {
    Failure {
        exit: Exit::Internal,
        error: e.into(),
    }
}

/// A library error becomes a failure with the exit code it names.
macro_rules! failure_from {
    ($($error:ty),*) => {$(
        impl From<$error> for Failure {
            fn from(e: $error) -> Self {
                Failure {
                    exit: e.exit(),
                    error: e.into(),
                }
            }
        }
    )*};
}

failure_from!(
    SearchError,
    selfplan_coordinator::RunError,
    selfplan_coordinator::study::compare::CompareError,
    selfplan_coordinator::process::serve::ServeError,
    selfplan_coordinator::process::closed_loop::ClosedLoopError
);

/// Exit 0 if a verified plan reached the goal, else 1.
pub fn reached(yes: bool) -> Exit {
    if yes { Exit::Success } else { Exit::NotReached }
}

pub fn inventory() -> Result<Exit, Failure> {
    let inv = Inventory::paper();
    selfplan_coordinator::outln!("{:<6} {:<38} {:<28} used by", "id", "description", "needs");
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
        selfplan_coordinator::outln!(
            "{:<6} {:<38} {:<28} {}",
            m.id.to_string(),
            m.description,
            needs,
            uses
        );
    }
    selfplan_coordinator::outln!("{} modules", inv.len());
    Ok(Exit::Success)
}

pub fn load(path: &Path) -> Result<Scenario, Failure> {
    Scenario::load(path).map_err(bad_input)
}

pub fn prepare(sc: Scenario) -> Result<Prepared, Failure> {
    Ok(lib::prepare(sc)?)
}

pub fn build_sim(sc: &Scenario) -> Result<Simulator, Failure> {
    Ok(lib::build_sim(sc)?)
}

/// One search as the commands run it: the library's, drawn on the terminal.
/// The studies' searches (`horizon`, `learn`): with `--progress FILE`, each seed's events are
/// appended to FILE (start .. end, the end from the search's figures: `verified` false, as a
/// study does not write a plan file).
pub fn search(
    flags: &SearchFlags,
    p: &Prepared,
    seed: u64,
    interrupted: &Arc<AtomicBool>,
) -> Result<Outcome, Failure> {
    let started = Instant::now();
    // The first search of this command starts the file; the others add to it.
    static OPENED: AtomicBool = AtomicBool::new(false);
    let append = OPENED.swap(true, Ordering::SeqCst);
    let mut view = EventView::start(flags, p, seed, append, started)
        .context("--progress")
        .map_err(bad_input)?;
    let res = lib::Resumable::default();
    let out = lib::search_resumable(flags, p, seed, &res, interrupted, &mut view);
    view.finish();
    let out = out?;
    view.emit(&selfplan_coordinator::decide::progress::end_of_outcome(
        &out,
        started.elapsed().as_secs_f64(),
    ));
    Ok(out)
}

pub fn filters(path: &Path) -> Result<Exit, Failure> {
    let sc = load(path)?;
    let inv = sc.inventory();
    let report = apply_filters(inv, &sc.task, &sc.robot);
    selfplan_coordinator::outln!(
        "scenario {} ({}), robot {}",
        sc.name,
        path.display(),
        sc.robot.name
    );
    selfplan_coordinator::outln!("{} modules in the inventory; removed:", inv.len());
    selfplan_coordinator::outln!(
        "{:<6} {:<38} {:<8} {:<16} reason",
        "id",
        "description",
        "level",
        "filter"
    );
    for r in &report.removed {
        selfplan_coordinator::outln!(
            "{:<6} {:<38} {:<8} {:<16} {}",
            r.id.to_string(),
            r.description,
            r.level.name(),
            r.filter,
            r.reason
        );
    }
    selfplan_coordinator::outln!("{} removed", report.removed.len());
    let ids: Vec<String> = report
        .reduced
        .ids()
        .iter()
        .map(ToString::to_string)
        .collect();
    selfplan_coordinator::outln!(
        "reduced inventory ({} modules): {}",
        report.reduced.len(),
        ids.join(" ")
    );
    Ok(Exit::Success)
}

pub fn plan(args: &PlanArgs) -> Result<Exit, Failure> {
    let started = Instant::now();
    let mut sc = match &args.scenario {
        Some(path) => load(path)?,
        None => Scenario::builtin().map_err(bad_input)?,
    };
    if let Some(path) = &args.start_state {
        sc.start_state = Some(
            selfplan_coordinator::formats::planfile::read_start_state(path).map_err(bad_input)?,
        );
    }
    let p = match &args.library {
        Some(path) => {
            let mut inputs = vec![path.as_path()];
            inputs.extend(args.start_state.as_deref());
            check_search_outputs(&args.out, &args.flags, &inputs)?;
            let library = Library::load(path).map_err(bad_input)?;
            let (p, usage) = lib::prepare_with_library(sc, &library)?;
            say_library(path, &usage, args.flags.quiet);
            p
        }
        None => {
            let inputs: Vec<&Path> = args.start_state.as_deref().into_iter().collect();
            check_search_outputs(&args.out, &args.flags, &inputs)?;
            prepare(sc)?
        }
    };
    let res = lib::Resumable {
        out: args.out.clone(),
        ..lib::Resumable::default()
    };
    search_and_write(p, args.seed, (&args.flags, None), started, res)
}

/// Says (on standard error, unless `quiet`) which library entries a search took and why the
/// others were left.
fn say_library(path: &Path, usage: &lib::LibraryUse, quiet: bool) {
    if quiet {
        return;
    }
    let used: Vec<String> = usage
        .used
        .iter()
        .map(|(name, m)| format!("{name} (module {})", m.id))
        .collect();
    eprintln!(
        "library {}: {} of {} entries taken{}{}",
        path.display(),
        usage.used.len(),
        usage.used.len() + usage.skipped.len(),
        if used.is_empty() { "" } else { ": " },
        used.join(", ")
    );
    for (name, why) in &usage.skipped {
        eprintln!("  {name} left out: {why}");
    }
}

/// `selfplan resume`'s arguments.
#[derive(clap::Args, Debug)]
pub struct ResumeArgs {
    /// A checkpoint written by `selfplan plan --checkpoint FILE` (or `replan`).
    checkpoint: PathBuf,
    /// Where to write the plan; default: where the interrupted run was to write it.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Run in this process (the saved run's mode otherwise): the same plan either way.
    #[arg(long)]
    in_process: bool,
    /// Evaluation threads in process (the saved run's otherwise).
    #[arg(long)]
    threads: Option<usize>,
    /// Sim-worker processes (the saved run's otherwise): the same plan whatever the count.
    #[arg(long)]
    workers: Option<u32>,
    /// No progress display.
    #[arg(long)]
    quiet: bool,
}

/// Continues a checkpointed search: exit 2 when the checkpoint is damaged, of another format
/// version, or its scenario file changed since.
pub fn resume(args: &ResumeArgs) -> Result<Exit, Failure> {
    let started = Instant::now();
    let ck = selfplan_coordinator::formats::checkpoint::Checkpoint::load(&args.checkpoint)
        .map_err(bad_input)?;
    let mut sc = load(&ck.scenario)?;
    ck.check_scenario(&args.checkpoint, &sc.sha256)
        .map_err(bad_input)?;
    sc.start_state.clone_from(&ck.start_state);
    let out = args.out.clone().unwrap_or_else(|| ck.out.clone());
    check_search_outputs(&out, &SearchFlags::default(), &[&args.checkpoint])?;
    // The saved run's settings, with the overrides asked for (a new run name: the old one's
    // services may still be in use).
    let mut plan = ck.plan.clone();
    if args.in_process {
        plan.mode = Mode::InProcess {
            threads: args.threads,
        };
    }
    match &mut plan.mode {
        Mode::InProcess { threads } => {
            if args.threads.is_some() {
                *threads = args.threads;
            }
        }
        Mode::Processes(procs) => {
            procs.run = None;
            if args.workers.is_some() {
                procs.workers = args.workers;
            }
        }
    }
    // The view of the resumed search.
    let flags = SearchFlags {
        quiet: args.quiet,
        islands: Some(plan.islands),
        in_process: plan.in_process(),
        workers: match &plan.mode {
            Mode::Processes(procs) => procs.workers,
            Mode::InProcess { .. } => None,
        },
        ..SearchFlags::default()
    };
    // A library's macros as the checkpoint keeps them (the file may have grown since).
    let p = lib::prepare_with_macros(
        sc,
        ck.library.clone(),
        ck.prefix.clone(),
        ck.search.warm.clone(),
        &args.checkpoint.display().to_string(),
    )?;
    let (seed, replanned_from) = (ck.seed, ck.replanned_from.clone());
    let res = lib::Resumable {
        out,
        replanned_from,
        from: Some(ck),
    };
    search_and_write(p, seed, (&flags, Some(plan)), started, res)
}

/// `selfplan replan`'s arguments.
#[derive(clap::Args, Debug)]
pub struct ReplanArgs {
    /// The scenario as the robot now knows it (the terrain it found).
    scenario: PathBuf,
    /// The plan the robot has been executing (a plan file).
    old_plan: PathBuf,
    /// Modules of the old plan the robot has executed: they are kept, and the search plans
    /// what follows them from where they leave the robot on the new terrain.
    #[arg(long, value_name = "K")]
    executed: usize,
    /// Master seed; every random stream derives from it.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Where to write the new plan (the executed modules first, then the new ones).
    #[arg(long, default_value = "plan.json")]
    out: PathBuf,
    #[command(flatten)]
    flags: SearchFlags,
}

/// Re-plans from where the executed modules of an old plan leave the robot on a new scenario:
/// exit 2 if the old plan or `--executed` does not fit, or a module the robot executed cannot
/// run on the new terrain (the robot cannot be where the plan says).
pub fn replan(args: &ReplanArgs) -> Result<Exit, Failure> {
    let started = Instant::now();
    let sc = load(&args.scenario)?;
    // Every input read before the outputs are checked: none may be one of them.
    let old = read_plan(&args.old_plan, sc.inventory()).map_err(bad_input)?;
    check_search_outputs(&args.out, &args.flags, &[])?;
    let k = args.executed;
    let p = lib::prepare_replan(sc, &old.ids, k, &args.old_plan.display().to_string())?;
    let res = lib::Resumable {
        out: args.out.clone(),
        replanned_from: Some(ReplannedFrom {
            plan: args.old_plan.display().to_string(),
            sha256: old.file_sha256.clone(),
            executed: k,
        }),
        from: None,
    };
    search_and_write(p, args.seed, (&args.flags, None), started, res)
}

/// Searches on `p` (after its executed prefix, if any), verifies the whole plan (prefix and
/// what the search found) by a simulation from the start, prints it and writes the plan file.
/// The search runs as `how.0`, the flags, say, or by the plain settings `how.1` when given (a
/// resumed checkpoint's; the flags then say only what the view shows).
fn search_and_write(
    p: Prepared,
    seed: u64,
    how: (&SearchFlags, Option<RunPlan>),
    started: Instant,
    res: lib::Resumable,
) -> Result<Exit, Failure> {
    let (flags, plan) = how;
    let interrupted = interrupt();
    // `--progress -`: the events own standard output; the human summary goes to stderr.
    let to_stdout = flags.progress.as_deref() == Some(Path::new("-"));
    let mut view = EventView::start(flags, &p, seed, false, started)
        .context("--progress")
        .map_err(bad_input)?;
    let outcome = match plan {
        None => lib::search_resumable(flags, &p, seed, &res, &interrupted, &mut view),
        Some(plan) => load_cluster(&plan).and_then(|cluster| {
            lib::search::run_plan(&plan, cluster, &p, seed, &res, &interrupted, &mut view)
        }),
    };
    view.finish();
    let outcome = outcome?;
    let lib::Resumable {
        out,
        replanned_from,
        ..
    } = res;
    let faults = outcome.faults.clone();
    let file = PlanFile::of_search(p, seed, outcome, started, replanned_from)?;
    view.emit(&selfplan_coordinator::decide::progress::end_of(&file));
    drop(view);
    if to_stdout {
        write_json(&out, &file)?;
        selfplan_coordinator::errln!(
            "selfplan: reached {}, {} modules executed, {} evaluations; wrote {}",
            file.reached,
            file.executed,
            file.evaluations,
            out.display()
        );
        return Ok(reached(file.reached && file.verified));
    }
    let whole: Vec<ModuleId> = file.plan.iter().copied().map(ModuleId).collect();
    print_table(&whole, file.executed);
    print_figures(&Evaluation {
        fitness: file.fitness,
        executed: file.executed,
        reached: file.reached,
        energy: file.energy,
        distance: file.distance,
        stop: file.stop.clone(),
    });
    selfplan_coordinator::outln!(
        "search: {} after {} generations, {} evaluations ({} simulated) on {} island(s), {} ({} sim-workers), {:.1} s; re-simulation {}",
        file.stop_reason,
        file.generations,
        file.evaluations,
        file.simulations,
        file.islands,
        file.mode,
        file.workers,
        file.wall_seconds,
        if file.verified { "matches" } else { "DIFFERS" }
    );
    if let Some(f) = &faults {
        selfplan_coordinator::outln!(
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
    let t = &file.timing;
    selfplan_coordinator::outln!(
        "timing: first generation at {:.3} s, stop decided at {:.3} s, plan ready {:.3} s later",
        t.first_generation_s.unwrap_or(f64::NAN),
        t.decided_s.unwrap_or(f64::NAN),
        t.decided_to_plan_s.unwrap_or(f64::NAN)
    );
    write_json(&out, &file)?;
    selfplan_coordinator::outln!("wrote {}", out.display());
    Ok(reached(file.reached && file.verified))
}

const REPLANNED: &str = "starts where its start_state says, not at the scenario's start";
/// A scenario and a plan file for it: a re-planned plan starts where its `start_state` says.
pub fn load_plan(scenario: &Path, plan: &Path) -> Result<(Scenario, lib::ReadPlan), Failure> {
    let mut sc = load(scenario)?;
    let read = read_plan(plan, sc.inventory()).map_err(bad_input)?;
    if let Some(s) = &read.start_state {
        lib::errln!("selfplan: note: {} {REPLANNED}", plan.display());
        sc.start_state = Some(s.clone());
    }
    Ok((sc, read))
}

pub fn verify(
    scenario: &Path,
    plan_path: &Path,
    expand: bool,
    trace: Option<&Path>,
) -> Result<Exit, Failure> {
    let (sc, read) = load_plan(scenario, plan_path)?;
    let inv = sc.inventory();
    if let Some(made_for) = &read.scenario_sha256
        && *made_for != sc.sha256
    {
        selfplan_coordinator::errln!(
            "selfplan: warning: {} was made for a scenario with SHA-256 {made_for}; {} has {}: the plan is checked against a different scenario",
            plan_path.display(),
            scenario.display(),
            sc.sha256
        );
    }
    let plan = read.ids;
    let report = apply_filters(inv, &sc.task, &sc.robot);
    let outside: Vec<String> = plan
        .iter()
        .filter(|id| !report.reduced.contains(**id))
        .map(ToString::to_string)
        .collect();
    if !outside.is_empty() {
        selfplan_coordinator::errln!(
            "selfplan: note: the plan uses modules outside the reduced inventory: {}",
            outside.join(" ")
        );
    }
    let sim = build_sim(&sc)?;
    if let Some(out) = trace {
        check_output("--trace", out)?;
    }
    let e = sim.evaluate(&plan);
    if let Some(out) = trace {
        let (text, n) = selfplan_coordinator::formats::trace::trace_text(&sim, &plan, &e)
            .ok_or_else(|| {
                internal(anyhow::anyhow!(
                    "the traced run differs from the evaluation"
                ))
            })?;
        write_output("--trace", out, text.as_bytes())?;
        selfplan_coordinator::errln!("selfplan: wrote {n} trace lines to {}", out.display());
    }
    print_table(&plan, e.executed);
    print_figures(&e);
    if expand {
        selfplan_coordinator::outln!(
            "{}",
            selfplan_coordinator::view::expanded_text(inv, &plan, e.executed)
        );
    }
    Ok(reached(e.reached))
}

pub fn print_figures(e: &Evaluation) {
    selfplan_coordinator::outln!("{}", selfplan_coordinator::view::figures_text(e));
}

/// The executed prefix in the form of the paper's Table 2.
pub fn print_table(plan: &[ModuleId], executed: u32) {
    selfplan_coordinator::outln!("{}", selfplan_coordinator::view::table_text(plan, executed));
}

/// Checks before a search that `path`, the output of `flag`, can be written (exit 2 if not):
/// absent or a regular file, not an input of this command, in a directory that takes files.
pub fn check_output(flag: &str, path: &Path) -> Result<(), Failure> {
    files::check_output(path)
        .map(|_| ())
        .with_context(|| flag.to_string())
        .map_err(bad_input)
}

/// Checks the outputs of a search before it starts: the plan file `out`, the checkpoint and the
/// progress file the flags name, each writable and each its own file (`also`: inputs a flag
/// may not name either, as the checkpoint `resume` reads).
pub fn check_search_outputs(
    out: &Path,
    flags: &SearchFlags,
    also: &[&Path],
) -> Result<(), Failure> {
    check_output("--out", out)?;
    let mut outs = vec![out];
    if let Some(ck) = &flags.checkpoint {
        check_output("--checkpoint", ck)?;
        outs.push(ck);
    }
    if let Some(p) = flags.progress.as_deref().filter(|p| p.as_os_str() != "-") {
        check_output("--progress", p)?;
        outs.push(p);
    }
    // Inputs read later (the run file) or meant to be replaced by the search (the checkpoint
    // `resume` reads) are not among the files read so far: each output is checked against them.
    let inputs = also.iter().copied().chain(flags.cluster.as_deref());
    for input in inputs {
        for o in &outs {
            files::check_distinct(&[input, o]).map_err(|_| {
                bad_input(anyhow::anyhow!(
                    "{}: is {}, an input of this command; choose another output",
                    o.display(),
                    input.display()
                ))
            })?;
        }
    }
    files::check_distinct(&outs).map_err(bad_input)
}

/// Writes the plan file; if `out` cannot be written after all, the plan is saved beside it (or
/// in the current or temporary directory) and the error says where (exit 3).
pub fn write_json(out: &Path, file: &PlanFile) -> Result<(), Failure> {
    let text = serde_json::to_string_pretty(file).map_err(internal)? + "\n";
    match files::write_or_save(out, text.as_bytes()) {
        (Some(_), None) => Ok(()),
        (Some(saved), Some(e)) => Err(internal(anyhow::anyhow!(
            "cannot write the plan to {}: {e}; it is saved in {}",
            out.display(),
            saved.display()
        ))),
        (None, e) => {
            // Nowhere would take it: the plan goes to stdout, so it is not lost.
            selfplan_coordinator::outln!("{text}");
            Err(internal(anyhow::anyhow!(
                "cannot write the plan to {} ({}) nor anywhere else: it is printed above",
                out.display(),
                e.map(|e| e.to_string()).unwrap_or_default()
            )))
        }
    }
}

/// Writes `out` whole (a fresh temporary file beside it, synced, renamed), the output of
/// `flag`: exit 2 if it cannot be.
pub fn write_output(flag: &str, out: &Path, bytes: &[u8]) -> Result<(), Failure> {
    files::write_file(out, bytes)
        .with_context(|| flag.to_string())
        .map_err(bad_input)
}

/// A flag SIGINT and SIGTERM raise (a warning if they cannot be handled).
pub fn interrupt() -> Arc<AtomicBool> {
    let flag = Arc::new(AtomicBool::new(false));
    let f = Arc::clone(&flag);
    if let Err(e) = ctrlc::set_handler(move || f.store(true, Ordering::SeqCst)) {
        selfplan_coordinator::errln!("selfplan: warning: cannot handle SIGINT/SIGTERM: {e}");
    }
    flag
}

/// The run file of `plan`'s processes across hosts, if it has one.
fn load_cluster(plan: &RunPlan) -> Result<Option<lib::RunFile>, SearchError> {
    match &plan.mode {
        Mode::Processes(procs) => match &procs.cluster {
            Some(path) => Ok(Some(lib::RunFile::load(path)?)),
            None => Ok(None),
        },
        Mode::InProcess { .. } => Ok(None),
    }
}
