//! The search every command runs (`plan`, `replan`, `resume`, `horizon`, `learn`, `compare`,
//! the service): [`search`] resolves the flags into a [`RunPlan`] and [`run_plan`] runs it,
//! in this process ([`in_process`]) or on island and sim-worker processes
//! ([`crate::process::cluster`], feature `process`), and gives an [`Outcome`]. This is the
//! dispatcher at the top of the house: the vocabulary it speaks is [`crate::run`]'s, and
//! nothing below imports it.

pub mod evaluate;
pub mod in_process;

use crate::formats::checkpoint::{Checkpoint, Saver};
use crate::formats::planfile::ReplannedFrom;
use crate::formats::runfile::RunFile;
use crate::run::error::{SearchError, bad};
use crate::run::flags::SearchFlags;
use crate::run::outcome::Outcome;
use crate::run::plan::{Mode, RunPlan, resolve};
use crate::run::prepared::Prepared;
use crate::run::view::RunView;
use selfplan_island::SearchSpec;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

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
    let cluster = match &flags.cluster {
        Some(path) => Some(RunFile::load(path)?),
        None => None,
    };
    let plan = resolve(flags, &p.sc, cluster.as_ref())?;
    run_plan(&plan, cluster, p, seed, res, interrupted, view)
}

/// The search of `p` with `seed` that `plan` says (across the hosts of `cluster`, the run file
/// of `plan`'s processes, loaded by the caller), saving checkpoints and continuing `res.from`.
/// Output paths are checked here, before anything starts.
pub fn run_plan(
    plan: &RunPlan,
    cluster: Option<RunFile>,
    p: &Prepared,
    seed: u64,
    res: &Resumable,
    interrupted: &Arc<AtomicBool>,
    view: &mut dyn RunView,
) -> Result<Outcome, SearchError> {
    let started = Instant::now();
    let sc = &p.sc;
    let spec = SearchSpec {
        seed,
        islands: plan.islands,
        ga: sc.ga,
        stop: selfplan_island::StopRules {
            max_evaluations: plan.max_evaluations.or(sc.stop.max_evaluations),
            ..sc.stop
        },
        migration: plan.migration.clone(),
        genes: p.genes.clone(),
        warm: p.warm.clone(),
        strategies: sc.islands.strategies.clone(),
    };
    if let Some(ck) = &res.from
        && ck.search != spec
    {
        return Err(bad(format!(
            "the checkpoint's search (seed {}, {} islands, its GA, stop, migration and genes) is not the one these settings give (seed {seed}, {} islands)",
            ck.search.seed, ck.search.islands, plan.islands
        )));
    }
    if let Some(at) = &plan.checkpoint {
        crate::formats::files::check_output(&at.path)
            .map_err(|e| bad(format!("--checkpoint: {e}")))?;
    }
    let saver = plan.checkpoint.as_ref().map(|at| {
        let path = absolute(&at.path);
        let mut kept = plan.clone();
        if let Some(c) = &mut kept.checkpoint {
            c.path.clone_from(&path);
        }
        Saver {
            path,
            every: at.every,
            base: Checkpoint {
                scenario: absolute(&sc.path),
                scenario_sha256: sc.sha256.clone(),
                seed,
                out: absolute(&res.out),
                search: spec.clone(),
                plan: kept,
                prefix: p.prefix().to_vec(),
                replanned_from: res.replanned_from.clone(),
                start_state: sc.start_state.clone(),
                library: p.library.clone(),
                generation: 0,
                islands: Vec::new(),
                history: Vec::new(),
                first_success: None,
                elapsed_s: 0.0,
            },
            before: res.from.as_ref().map_or(0.0, |c| c.elapsed_s),
        }
    });
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    match &plan.mode {
        Mode::InProcess { threads } => in_process::search_in_process(
            &spec,
            &p.sim,
            plan.incremental,
            threads.unwrap_or(cores),
            (saver.as_ref(), res.from.as_ref()),
            interrupted,
            started,
            view,
        ),
        Mode::Processes(procs) => {
            if let Some(dir) = &procs.log_dir {
                if !dir.is_dir() {
                    return Err(bad(format!("--log {}: not a directory", dir.display())));
                }
                // The islands write island-<n>.jsonl there: a directory that takes no file is
                // the user's to fix (exit 2), not a fault of the run.
                crate::formats::files::check_output(&dir.join("island-0.jsonl"))
                    .map_err(|e| bad(format!("--log {}: {e}", dir.display())))?;
            }
            on_processes(
                plan,
                procs,
                cluster,
                p,
                &spec,
                saver,
                res,
                cores,
                interrupted,
                view,
            )
        }
    }
}

/// The run on island and sim-worker processes.
#[cfg(feature = "process")]
#[allow(clippy::too_many_arguments)]
fn on_processes(
    plan: &RunPlan,
    procs: &crate::run::plan::Processes,
    cluster: Option<RunFile>,
    p: &Prepared,
    spec: &SearchSpec,
    saver: Option<Saver>,
    res: &Resumable,
    cores: usize,
    interrupted: &Arc<AtomicBool>,
    view: &mut dyn RunView,
) -> Result<Outcome, SearchError> {
    use crate::process::cluster::{ClusterOptions, run_cluster};
    use std::time::Duration;
    let workers = procs.workers.unwrap_or(
        u32::try_from(cores)
            .unwrap_or(1)
            .min(crate::limits::MAX_WORKERS),
    );
    let opts = ClusterOptions {
        run: procs.run.clone().unwrap_or_else(default_run_name),
        workers,
        deterministic: procs.deterministic,
        log_dir: procs.log_dir.clone(),
        worker_deadline: Duration::from_secs_f64(procs.worker_deadline_s),
        max_tries: procs.max_tries,
        island_deadline: procs.island_deadline_s.map(Duration::from_secs_f64),
        crash_modulo: procs.crash_modulo,
        incremental: plan.incremental,
        cluster,
        checkpoint: saver,
        resume: res.from.clone(),
    };
    Ok(run_cluster(p, spec, &opts, interrupted, view)?)
}

/// Without the `process` feature there are no island processes to run.
#[cfg(not(feature = "process"))]
#[allow(clippy::too_many_arguments)]
fn on_processes(
    _: &RunPlan,
    _: &crate::run::plan::Processes,
    _: Option<RunFile>,
    _: &Prepared,
    _: &SearchSpec,
    _: Option<Saver>,
    _: &Resumable,
    _: usize,
    _: &Arc<AtomicBool>,
    _: &mut dyn RunView,
) -> Result<Outcome, SearchError> {
    Err(bad(
        "this build of selfplan has no island processes (feature `process`): use --in-process"
            .into(),
    ))
}

/// `p` absolute, so `resume` works from any directory.
fn absolute(p: &Path) -> PathBuf {
    std::fs::canonicalize(p)
        .unwrap_or_else(|_| std::env::current_dir().map_or_else(|_| p.to_path_buf(), |d| d.join(p)))
}

/// A name no other run on this machine has: the process id and the start time.
#[cfg(feature = "process")]
fn default_run_name() -> String {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    format!("{}-{:x}", std::process::id(), nanos & 0xffff_ffff_ffff)
}
