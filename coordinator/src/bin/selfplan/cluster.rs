//! The island system on one host: starts the sim-worker and island processes, wires itself to
//! them over iceoryx2, watches them (exits, restarts of dead workers, lost islands), decides
//! when the run stops and gathers the best plan. The decisions are the pure
//! [`RunTracker`]'s; this module is the processes and the transport around it.

use crate::Outcome;
use anyhow::{Context as _, anyhow, bail};
use iceoryx2::prelude::*;
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use selfplan_coordinator::{Faults, Reported, RunTracker, Scenario};
use selfplan_island::{IslandSpec, Member, SearchSpec, StopReason};
use selfplan_proto::ipc::{
    self, Control, ControlKind, ControlPublisher, Ipc, Layout, PlanSubscriber, ReportKind,
    ReportSubscriber, Wake, WakeNotifier,
};
use selfplan_proto::{MessageKind, ModuleId, PROTOCOL_VERSION};
use selfplan_sim::WorkerSpec;
use std::os::unix::process::{CommandExt as _, ExitStatusExt as _};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// How the processes are run.
#[derive(Debug, Clone)]
pub struct ClusterOptions {
    pub run: String,
    pub workers: u32,
    pub deterministic: bool,
    pub log_dir: Option<PathBuf>,
    pub worker_deadline: Duration,
    pub max_tries: u32,
    pub crash_modulo: Option<u64>,
    pub quiet: bool,
    pub wall_seconds: Option<f64>,
}

/// How long workers get to start, and processes to exit when told.
const START_TIMEOUT: Duration = Duration::from_secs(60);
const EXIT_TIMEOUT: Duration = Duration::from_secs(5);
/// Worker restarts over a run before a dead slot stays dead.
const MAX_RESTARTS: u32 = 200;
const TICK: Duration = Duration::from_millis(50);
/// How long islands get to finish once the run is stopped.
const STOP_TIMEOUT: Duration = Duration::from_secs(30);

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    Island(u32),
    Worker(u32),
}

struct Proc {
    role: Role,
    child: Child,
}

/// Run directories (spec files) live in the temporary directory under this prefix.
const RUN_DIR_PREFIX: &str = "selfplan-run-";

/// Removes the run directories of coordinators that died without cleaning up (SIGKILL).
fn remove_stale_run_dirs() {
    let Ok(entries) = std::fs::read_dir(std::env::temp_dir()) else {
        return;
    };
    for e in entries.flatten() {
        let path = e.path();
        let is_run = e
            .file_name()
            .to_str()
            .is_some_and(|n| n.starts_with(RUN_DIR_PREFIX));
        if !is_run {
            continue;
        }
        let owner = std::fs::read_to_string(path.join("pid"))
            .ok()
            .and_then(|p| p.trim().parse::<u32>().ok());
        let alive = owner.is_some_and(|pid| Path::new(&format!("/proc/{pid}")).exists());
        if owner.is_some() && !alive {
            match std::fs::remove_dir_all(&path) {
                Ok(()) => tracing::info!("removed {} of a dead run", path.display()),
                Err(e) => tracing::warn!("cannot remove {}: {e}", path.display()),
            }
        }
    }
}

struct Cluster {
    layout: Layout,
    dir: PathBuf,
    /// This executable: it runs the island and worker processes under their names.
    exe: PathBuf,
    procs: Vec<Proc>,
    node: Node<Ipc>,
    control: ControlPublisher,
    island_wakes: Vec<WakeNotifier>,
    worker_wakes: Vec<WakeNotifier>,
    reports: ReportSubscriber,
    bests: PlanSubscriber,
    restarts: u32,
}

impl Cluster {
    fn spawn(&mut self, role: Role) -> anyhow::Result<()> {
        let (name, spec, flag, n) = match role {
            Role::Island(i) => (crate::ISLAND_NAME, "island.spec", "--island", i),
            Role::Worker(w) => (crate::WORKER_NAME, "worker.spec", "--slot", w),
        };
        let exe = &self.exe;
        let child = Command::new(exe)
            .arg0(name)
            .arg("--spec")
            .arg(self.dir.join(spec))
            .arg(flag)
            .arg(n.to_string())
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            // Its own process group: a terminal's Ctrl-C reaches the coordinator only, which
            // then stops everyone in order.
            .process_group(0)
            .spawn()
            .with_context(|| format!("cannot start {} as {name}", exe.display()))?;
        self.procs.push(Proc { role, child });
        Ok(())
    }

    fn order(&self, kind: ControlKind, target: u32, value: u64) {
        let c = Control::new(self.layout.run_id, kind, target, value);
        match ipc::send_fixed(&self.control, c) {
            Ok(_) => {}
            Err(e) => tracing::error!("cannot send {kind:?}: {e}"),
        }
        for n in self.island_wakes.iter().chain(&self.worker_wakes) {
            if let Err(e) = n.notify() {
                tracing::warn!("cannot wake a process: {e:?}");
            }
        }
    }

    /// Reaps exited children; returns their roles and how they ended.
    fn reap(&mut self) -> Vec<(Role, String)> {
        let mut gone = Vec::new();
        self.procs.retain_mut(|p| match p.child.try_wait() {
            Ok(Some(status)) => {
                let how = match (status.code(), status.signal()) {
                    (Some(c), _) => format!("exit code {c}"),
                    (_, Some(s)) => format!("signal {s}"),
                    _ => "unknown status".to_string(),
                };
                gone.push((p.role, how));
                false
            }
            Ok(None) => true,
            Err(e) => {
                tracing::error!("cannot wait for {:?}: {e}", p.role);
                true
            }
        });
        if !gone.is_empty() {
            // Their iceoryx2 ports go, so nobody delivers into a dead process's buffers.
            let n = ipc::cleanup_dead_nodes(&self.node);
            tracing::debug!(cleaned = n, "dead nodes cleaned");
        }
        gone
    }

    fn stop_all(&mut self) {
        self.order(ControlKind::Shutdown, 0, 0);
        let until = Instant::now() + EXIT_TIMEOUT;
        while !self.procs.is_empty() && Instant::now() < until {
            self.reap();
            std::thread::sleep(Duration::from_millis(20));
        }
        for p in &mut self.procs {
            tracing::warn!("{:?} did not exit when told: killing it", p.role);
            let _ = p.child.kill();
            let _ = p.child.wait();
        }
        self.procs.clear();
        ipc::cleanup_dead_nodes(&self.node);
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        if !self.procs.is_empty() {
            self.stop_all();
        }
        if let Err(e) = std::fs::remove_dir_all(&self.dir) {
            tracing::warn!("cannot remove {}: {e}", self.dir.display());
        }
    }
}

/// Runs the search on island and sim-worker processes.
pub fn run_cluster(
    sc: &Scenario,
    search: &SearchSpec,
    opts: &ClusterOptions,
    interrupted: &Arc<AtomicBool>,
) -> anyhow::Result<Outcome> {
    let started = Instant::now();
    let islands = search.islands;
    let layout = Layout {
        run: opts.run.clone(),
        run_id: ipc::run_id(&opts.run),
        islands,
        workers: opts.workers,
        batch: u32::try_from(search.ga.population).unwrap_or(u32::MAX),
        max_len: u32::try_from(search.ga.max_length).unwrap_or(u32::MAX),
        migrants: u32::try_from(search.migration.count).unwrap_or(u32::MAX),
    };
    let exe = std::env::current_exe().context("cannot find this executable")?;
    remove_stale_run_dirs();
    let dir = std::env::temp_dir().join(format!("{RUN_DIR_PREFIX}{}", opts.run));
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let parent = std::process::id();
    std::fs::write(dir.join("pid"), parent.to_string())
        .with_context(|| format!("cannot write {}", dir.join("pid").display()))?;
    let island_spec = IslandSpec {
        layout: layout.clone(),
        search: search.clone(),
        deterministic: opts.deterministic,
        worker_deadline_ms: u64::try_from(opts.worker_deadline.as_millis()).unwrap_or(u64::MAX),
        max_tries: opts.max_tries,
        log_dir: opts.log_dir.clone(),
        parent,
    };
    let worker_spec = WorkerSpec {
        layout: layout.clone(),
        robot: sc.robot.clone(),
        sim: sc.sim,
        steps: sc.steps.clone(),
        macros: sc.macros.clone(),
        crash_modulo: opts.crash_modulo,
        parent,
    };
    for (name, bytes) in [
        ("island.spec", postcard::to_stdvec(&island_spec)),
        ("worker.spec", postcard::to_stdvec(&worker_spec)),
    ] {
        let bytes = bytes.with_context(|| format!("cannot encode {name}"))?;
        let path = dir.join(name);
        std::fs::write(&path, bytes).with_context(|| format!("cannot write {}", path.display()))?;
    }
    let node = ipc::create_node("selfplan-coordinator")?;
    let stale = ipc::cleanup_dead_nodes(&node);
    if stale > 0 {
        tracing::info!("cleaned the resources of {stale} dead iceoryx2 node(s) of earlier runs");
    }
    let mut island_wakes = Vec::new();
    for i in 0..islands {
        island_wakes.push(layout.wake(&node, Wake::Island(i))?.notifier()?);
    }
    let mut worker_wakes = Vec::new();
    for w in 0..opts.workers {
        worker_wakes.push(layout.wake(&node, Wake::Worker(w))?.notifier()?);
    }
    let listener = layout.wake(&node, Wake::Coordinator)?.listener()?;
    let mut c = Cluster {
        control: layout.control(&node)?.publisher()?,
        reports: layout.report(&node)?.subscriber()?,
        bests: layout.best(&node)?.subscriber()?,
        layout,
        dir,
        exe,
        procs: Vec::new(),
        node,
        island_wakes,
        worker_wakes,
        restarts: 0,
    };

    // Workers first: islands start sending at once.
    for w in 0..opts.workers {
        c.spawn(Role::Worker(w))?;
    }
    let mut ready = vec![false; opts.workers as usize];
    let until = Instant::now() + START_TIMEOUT;
    while ready.iter().any(|r| !r) {
        if Instant::now() > until {
            bail!("sim-workers not ready after {} s", START_TIMEOUT.as_secs());
        }
        if let Some((role, how)) = c.reap().into_iter().next() {
            bail!("{role:?} ended during start-up ({how}); see its error above");
        }
        for (k, r) in drain_reports(&mut c)? {
            if k == ReportKind::WorkerReady
                && let Some(x) = ready.get_mut(r.from as usize)
            {
                *x = true;
            }
        }
        ipc::wait_for_wake(&listener, TICK)?;
    }
    for i in 0..islands {
        c.spawn(Role::Island(i))?;
    }

    let mut tracker = RunTracker::new(islands, search.stop, opts.deterministic);
    let mut faults = Faults::default();
    let mut latest: Vec<Option<ipc::Report>> = vec![None; islands as usize];
    let mut display = Display::new(islands, opts.quiet, search.stop.max_generations);
    let mut stop: Option<(Option<u64>, StopReason)> = None;
    let mut down: Vec<u32> = Vec::new();
    let mut stopped_at: Option<Instant> = None;
    loop {
        // Reports and improvements.
        for (k, r) in drain_reports(&mut c)? {
            let res = match k {
                ReportKind::Progress => {
                    if let Some(x) = latest.get_mut(r.from as usize) {
                        *x = Some(r);
                    }
                    tracker.progress(
                        r.from,
                        Reported {
                            generation: r.generation,
                            evaluations: r.evaluations,
                            simulations: r.simulations,
                            best_fitness: r.best_fitness,
                            reached: r.reached != 0,
                            stall: r.stall,
                        },
                    )
                }
                ReportKind::Finished => {
                    if let Some(x) = latest.get_mut(r.from as usize)
                        && x.is_none_or(|l| l.generation <= r.generation)
                    {
                        *x = Some(r);
                    }
                    tracker.finished(r.from)
                }
                ReportKind::WorkerReady => {
                    if let Some(pos) = down.iter().position(|&w| w == r.from) {
                        down.remove(pos);
                        c.order(ControlKind::WorkerUp, r.from, 0);
                    }
                    Ok(())
                }
            };
            if let Err(e) = res {
                tracing::error!("bad report: {e}");
            }
        }
        drain_bests(&mut c, &mut tracker)?;
        // Exits.
        for (role, how) in c.reap() {
            match role {
                Role::Worker(w) => {
                    c.order(ControlKind::WorkerLost, w, 0);
                    if c.restarts < MAX_RESTARTS {
                        c.restarts += 1;
                        faults.workers_restarted += 1;
                        display.note(format!("sim-worker {w} ended ({how}); its plans go to the others; restarting it"));
                        down.push(w);
                        c.spawn(Role::Worker(w))?;
                    } else {
                        display.note(format!("sim-worker {w} ended ({how}); {MAX_RESTARTS} restarts used, it stays down"));
                    }
                }
                Role::Island(i) => {
                    if tracker.is_lost(i) {
                        continue;
                    }
                    let clean = latest
                        .get(i as usize)
                        .copied()
                        .flatten()
                        .is_some_and(|r| r.kind == ReportKind::Finished as u16);
                    if !clean {
                        display.note(format!(
                            "island {i} died ({how}); the others go on without it"
                        ));
                        faults.islands_lost.push(i);
                        let _ = tracker.lost(i);
                        c.order(ControlKind::IslandLost, i, 0);
                    }
                }
            }
        }
        if c.procs.iter().all(|p| matches!(p.role, Role::Worker(_))) && !tracker.all_done() {
            // Every island is gone without finishing.
            for i in 0..islands {
                let _ = tracker.lost(i);
            }
        }
        // Decisions.
        if stop.is_none() {
            if interrupted.load(Ordering::SeqCst) {
                stop = Some((None, StopReason::Interrupted));
                c.order(ControlKind::StopNow, 0, 0);
            } else if opts
                .wall_seconds
                .is_some_and(|w| started.elapsed().as_secs_f64() >= w)
            {
                stop = Some((None, StopReason::WallTime));
                c.order(ControlKind::StopNow, 0, 0);
            } else if opts.deterministic {
                if let Some((g, reason)) = tracker.stop_generation() {
                    stop = Some((Some(g), reason));
                    c.order(ControlKind::StopAt, 0, g);
                }
            } else if let Some(reason) = tracker.stop_now() {
                stop = Some((None, reason));
                c.order(ControlKind::StopNow, 0, 0);
            }
            if c.procs.iter().all(|p| matches!(p.role, Role::Island(_)))
                && stop.is_none()
                && c.restarts >= MAX_RESTARTS
            {
                display.note("no sim-worker left: stopping".to_string());
                stop = Some((None, StopReason::Interrupted));
                c.order(ControlKind::StopNow, 0, 0);
            }
        }
        display.update(&latest);
        if tracker.all_done() {
            break;
        }
        if stop.is_some() {
            let t = *stopped_at.get_or_insert_with(Instant::now);
            if t.elapsed() > STOP_TIMEOUT {
                display.note(format!(
                    "islands did not finish within {} s of the stop: shutting them down",
                    STOP_TIMEOUT.as_secs()
                ));
                break;
            }
        }
        ipc::wait_for_wake(&listener, TICK)?;
    }
    c.stop_all();
    display.finish();
    // Whatever arrived before the processes exited.
    drain_bests(&mut c, &mut tracker)?;
    for r in latest.iter().flatten() {
        faults.plans_retried += r.retried;
        faults.plans_quarantined += r.quarantined;
        faults.late_results += r.late_results;
        faults.undelivered += r.undelivered;
        faults.migrants_sent += r.migrants_sent;
        faults.migrants_accepted += r.migrants_accepted;
        faults.migrants_refused += r.migrants_refused;
    }
    let (at, reason) = match stop {
        Some(s) => s,
        None => match tracker.stop_generation() {
            Some((g, r)) => (Some(g), r),
            None => (None, StopReason::Interrupted),
        },
    };
    let (best_island, best) = match tracker.best_at(at) {
        Some((i, m)) => (Some(i), Some(m.clone())),
        None => (None, None),
    };
    let (evaluations, simulations) = tracker.totals_at(at);
    let generations = at.unwrap_or_else(|| {
        latest
            .iter()
            .flatten()
            .map(|r| r.generation)
            .max()
            .unwrap_or(0)
    });
    let history = tracker.best_history(generations);
    let first_success = tracker
        .first_reached()
        .map(|g| (g, tracker.totals_at(Some(g)).0));
    let improvements = (0..islands)
        .flat_map(|i| {
            let bests = tracker.bests(i);
            bests
                .iter()
                .enumerate()
                .skip(1)
                .filter(|(_, (g, _))| *g <= generations)
                .map(move |(k, (g, m))| (i, *g, Some(bests[k - 1].1.clone()), m.clone()))
        })
        .collect();
    Ok(Outcome {
        islands,
        mode: if opts.deterministic {
            "deterministic"
        } else {
            "async"
        }
        .to_string(),
        workers: opts.workers,
        run: Some(opts.run.clone()),
        history,
        improvements,
        first_success,
        best,
        best_island,
        reason,
        generations,
        evaluations,
        simulations,
        modules: latest.iter().flatten().map(|r| r.modules).sum(),
        faults: Some(faults),
    })
}

fn drain_reports(c: &mut Cluster) -> anyhow::Result<Vec<(ReportKind, ipc::Report)>> {
    let run = c.layout.run_id;
    let mut out = Vec::new();
    while let Some(s) = c
        .reports
        .receive()
        .map_err(|e| anyhow!("report receive: {e:?}"))?
    {
        let r = *s.payload();
        drop(s);
        match r.kind_for(run) {
            Some(k) => out.push((k, r)),
            None => tracing::warn!("ignored a report of another run or protocol"),
        }
    }
    Ok(out)
}

fn drain_bests(c: &mut Cluster, tracker: &mut RunTracker) -> anyhow::Result<()> {
    let run = c.layout.run_id;
    while let Some(s) = c
        .bests
        .receive()
        .map_err(|e| anyhow!("best receive: {e:?}"))?
    {
        let h = *s.user_header();
        let genes = s.payload().to_vec();
        drop(s);
        if h.version != PROTOCOL_VERSION
            || h.kind != MessageKind::Best as u16
            || h.run != run
            || h.len as usize != genes.len()
        {
            tracing::warn!("ignored a malformed best-plan report");
            continue;
        }
        let m = Member {
            plan: genes.into_iter().map(ModuleId).collect(),
            eval: h.evaluation(),
        };
        if let Err(e) = tracker.best(h.island, h.generation, m) {
            tracing::error!("bad best-plan report: {e}");
        }
    }
    Ok(())
}

/// Live progress, one line per island.
struct Display {
    _multi: MultiProgress,
    bars: Vec<ProgressBar>,
    last: Vec<(Instant, u64)>,
    shown: Instant,
    quiet: bool,
}

impl Display {
    fn new(islands: u32, quiet: bool, generations: Option<u64>) -> Display {
        let multi = MultiProgress::with_draw_target(if quiet {
            ProgressDrawTarget::hidden()
        } else {
            ProgressDrawTarget::stderr()
        });
        let style = ProgressStyle::with_template("{prefix} {pos:>6}/{len} {wide_msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar());
        let bars = (0..islands)
            .map(|i| {
                let b = multi.add(ProgressBar::new(generations.unwrap_or(0)));
                b.set_style(style.clone());
                b.set_prefix(format!("island {i:>2} generation"));
                b
            })
            .collect();
        Display {
            _multi: multi,
            bars,
            last: vec![(Instant::now(), 0); islands as usize],
            shown: Instant::now(),
            quiet,
        }
    }

    fn note(&self, msg: String) {
        if self.quiet {
            eprintln!("selfplan: {msg}");
        } else {
            let _ = self._multi.println(format!("selfplan: {msg}"));
        }
    }

    fn update(&mut self, latest: &[Option<ipc::Report>]) {
        let now = Instant::now();
        if now.duration_since(self.shown) < Duration::from_millis(250) {
            return;
        }
        self.shown = now;
        for (i, r) in latest.iter().enumerate() {
            let Some(r) = r else { continue };
            let (t, e) = self.last[i];
            let dt = now.duration_since(t).as_secs_f64();
            let rate = if dt > 0.0 {
                (r.evaluations.saturating_sub(e)) as f64 / dt
            } else {
                0.0
            };
            self.last[i] = (now, r.evaluations);
            let b = &self.bars[i];
            b.set_position(r.generation);
            b.set_message(format!(
                "best {:>9.3}{}  {:>6.0} evals/s  migrants sent {} accepted {} refused {}",
                r.best_fitness,
                if r.reached != 0 { " (goal)" } else { "" },
                rate,
                r.migrants_sent,
                r.migrants_accepted,
                r.migrants_refused
            ));
        }
    }

    fn finish(&self) {
        for b in &self.bars {
            b.finish_and_clear();
        }
    }
}
