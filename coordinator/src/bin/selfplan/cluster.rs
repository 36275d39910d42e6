//! The coordinator of a run of island processes: starts its host's sim-workers and islands (and,
//! with a run file, asks every other host's agent to start theirs), watches them (exits,
//! restarts of dead workers, lost islands, unreachable and lost hosts), decides when the run
//! stops and gathers the best plan. The decisions are the pure [`RunTracker`]'s; this module is
//! the processes and the transport around it.

use crate::Outcome;
use crate::agent::StartRun;
use crate::bridge::{self, Bridge, BridgeSpec, Local};
use crate::host::{HostProcs, MAX_RESTARTS, Role, START_TIMEOUT};
use crate::net::{self, HostMap, Net, NetEvent};
use anyhow::{Context as _, anyhow};
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use selfplan_coordinator::{Faults, NetFaults, Reported, RunFile, RunTracker, Scenario};
use selfplan_island::{IslandSpec, Member, SearchSpec, StopReason};
use selfplan_proto::ipc::{
    self, Control, ControlKind, Layout, PlanSubscriber, ReportKind, ReportSubscriber, Wake,
};
use selfplan_proto::net::Body;
use selfplan_proto::{MessageKind, ModuleId, PROTOCOL_VERSION};
use selfplan_sim::WorkerSpec;
use std::path::PathBuf;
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
    /// Across the hosts of this run file (this host is its first).
    pub cluster: Option<RunFile>,
}

const TICK: Duration = Duration::from_millis(50);
/// How long islands get to finish once the run is stopped.
const STOP_TIMEOUT: Duration = Duration::from_secs(30);
/// How long agents get to acknowledge the final shutdown.
const SHUTDOWN_ACK_TIMEOUT: Duration = Duration::from_secs(3);

/// The coordinator's own ports, beside its host's processes.
struct Cluster {
    host: HostProcs,
    reports: ReportSubscriber,
    bests: PlanSubscriber,
    remote: Option<Remote>,
}

/// The other hosts of a `--cluster` run.
struct Remote {
    net: Arc<Net>,
    events: std::sync::mpsc::Receiver<NetEvent>,
    bridge: Bridge,
    map: HostMap,
}

impl Cluster {
    /// Orders every process of the run; orders about workers stay on this host (each host
    /// looks after its own workers).
    fn order(&self, kind: ControlKind, target: u32, value: u64) {
        let c = Control::new(self.host.layout.run_id, kind, target, value);
        self.host.order(c);
        if let Some(r) = &self.remote
            && !matches!(kind, ControlKind::WorkerLost | ControlKind::WorkerUp)
        {
            for h in 0..r.map.hosts() {
                if h != r.map.coordinator {
                    r.net.send(h, Body::Control(c));
                }
            }
        }
    }

    /// Stops every process: this host's, and the agents' (which stop their own).
    fn stop_all(&mut self) {
        if let Some(r) = &self.remote {
            self.order(ControlKind::Shutdown, 0, 0);
            let until = Instant::now() + SHUTDOWN_ACK_TIMEOUT;
            while Instant::now() < until
                && (0..r.map.hosts()).any(|h| h != r.map.coordinator && r.net.pending(h) > 0)
            {
                std::thread::sleep(TICK);
            }
        }
        self.host.stop_all();
    }
}

/// Starts the agents' part of the run: joins the network as the coordinator's host, starts the
/// bridge, waits for every agent and asks each to start its islands and workers.
fn start_remote(
    rf: &RunFile,
    layout: &Layout,
    island_spec: &IslandSpec,
    worker_spec: &WorkerSpec,
    display: &Display,
) -> anyhow::Result<Remote> {
    let me = &rf.hosts[0];
    let session = net::open(net::zenoh_config(rf, me)?)?;
    let map = HostMap::new(&layout.run, layout.run_id, rf);
    let (net, inbox) = Net::join(session.clone(), map.clone(), 0)?;
    let bridge = Bridge::start(
        BridgeSpec::for_host(island_spec, &map, 0, bridge::Role::Coordinator),
        Arc::clone(&net),
        inbox.envelopes,
    )?;
    let agents: Vec<String> = rf.hosts[1..].iter().map(|h| h.name.clone()).collect();
    display.note(format!(
        "coordinator on {} ({}); waiting for the agents of {}",
        me.name,
        me.endpoint,
        agents.join(", ")
    ));
    net::wait_for_agents(&session, &agents, START_TIMEOUT)?;
    for (k, h) in rf.hosts.iter().enumerate().skip(1) {
        let host_layout = Layout {
            workers: h.workers,
            ..layout.clone()
        };
        let start = StartRun {
            map: map.clone(),
            host: k as u32,
            island: IslandSpec {
                layout: host_layout.clone(),
                ..island_spec.clone()
            },
            worker: WorkerSpec {
                layout: host_layout,
                ..worker_spec.clone()
            },
        };
        let bytes = postcard::to_stdvec(&start).context("cannot encode the start order")?;
        let answer = net::ask_agent(&session, &h.name, bytes, START_TIMEOUT)?;
        display.note(format!(
            "host {}: {}",
            h.name,
            String::from_utf8_lossy(&answer)
        ));
    }
    Ok(Remote {
        net,
        events: inbox.events,
        bridge,
        map,
    })
}

/// Runs the search on island and sim-worker processes: on this host, or across the hosts of a
/// run file (`opts.cluster`).
pub fn run_cluster(
    sc: &Scenario,
    search: &SearchSpec,
    opts: &ClusterOptions,
    interrupted: &Arc<AtomicBool>,
) -> anyhow::Result<Outcome> {
    let started = Instant::now();
    let islands = search.islands;
    let (local_islands, workers): (Vec<u32>, u32) = match &opts.cluster {
        Some(rf) => (rf.hosts[0].island_ids().collect(), rf.hosts[0].workers),
        None => ((0..islands).collect(), opts.workers),
    };
    let layout = Layout {
        run: opts.run.clone(),
        run_id: ipc::run_id(&opts.run),
        islands,
        workers,
        batch: u32::try_from(search.ga.population).unwrap_or(u32::MAX),
        max_len: u32::try_from(search.ga.max_length).unwrap_or(u32::MAX),
        migrants: u32::try_from(search.migration.count).unwrap_or(u32::MAX),
    };
    let island_spec = IslandSpec {
        layout: layout.clone(),
        search: search.clone(),
        deterministic: opts.deterministic,
        worker_deadline_ms: u64::try_from(opts.worker_deadline.as_millis()).unwrap_or(u64::MAX),
        max_tries: opts.max_tries,
        log_dir: opts.log_dir.clone(),
        parent: 0,
    };
    let worker_spec = WorkerSpec {
        layout: layout.clone(),
        robot: sc.robot.clone(),
        sim: sc.sim,
        steps: sc.steps.clone(),
        macros: sc.macros.clone(),
        crash_modulo: opts.crash_modulo,
        parent: 0,
    };
    let mut display = Display::new(islands, opts.quiet, search.stop.max_generations);
    let host = HostProcs::new(
        layout.clone(),
        &opts.run,
        local_islands,
        island_spec.clone(),
        worker_spec.clone(),
    )?;
    let listener = layout.wake(&host.node, Wake::Coordinator)?.listener()?;
    let mut c = Cluster {
        reports: layout.report(&host.node)?.subscriber()?,
        bests: layout.best(&host.node)?.subscriber()?,
        host,
        remote: None,
    };
    if let Some(rf) = &opts.cluster {
        c.remote = Some(start_remote(
            rf,
            &layout,
            &island_spec,
            &worker_spec,
            &display,
        )?);
    }
    {
        let Cluster { host, reports, .. } = &mut c;
        let run = layout.run_id;
        host.start(
            || {
                Ok(drain_reports(reports, run)?
                    .into_iter()
                    .filter(|(k, _)| *k == ReportKind::WorkerReady)
                    .map(|(_, r)| r.from)
                    .collect())
            },
            || Ok(ipc::wait_for_wake(&listener, TICK)?),
        )?;
    }

    let mut tracker = RunTracker::new(islands, search.stop, opts.deterministic);
    let mut faults = Faults::default();
    let mut latest: Vec<Option<ipc::Report>> = vec![None; islands as usize];
    let mut stop: Option<(Option<u64>, StopReason)> = None;
    let mut stopped_at: Option<Instant> = None;
    // Whether each island's process is (as far as we know) running.
    let mut running = vec![true; islands as usize];
    // Hosts whose liveliness went, and since when.
    let mut unreachable: Vec<Option<Instant>> =
        vec![None; c.remote.as_ref().map_or(0, |r| r.map.hosts() as usize)];
    // Worker restarts on each other host, as its agent last said.
    let mut remote_restarts = vec![0u32; unreachable.len()];
    let grace = Duration::from_secs_f64(opts.cluster.as_ref().map_or(0.0, |rf| rf.grace_s));
    loop {
        // Reports and improvements.
        for (k, r) in drain_reports(&mut c.reports, c.host.layout.run_id)? {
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
                    c.host.worker_ready(r.from);
                    Ok(())
                }
            };
            if let Err(e) = res {
                tracing::error!("bad report: {e}");
            }
        }
        drain_bests(&mut c.bests, c.host.layout.run_id, &mut tracker)?;
        // Exits, here and on other hosts.
        let mut ended: Vec<(u32, String, bool)> = Vec::new();
        for (role, how) in c.host.reap() {
            match role {
                Role::Worker(w) => {
                    let (restarted, msg) = c.host.worker_exited(w, &how)?;
                    if restarted {
                        faults.workers_restarted += 1;
                    }
                    display.note(msg);
                }
                Role::Island(i) => {
                    let clean = latest
                        .get(i as usize)
                        .copied()
                        .flatten()
                        .is_some_and(|r| r.kind == ReportKind::Finished as u16);
                    ended.push((i, how, clean));
                }
            }
        }
        let mut lost_hosts: Vec<u32> = Vec::new();
        if let Some(r) = &c.remote {
            for l in r.bridge.local.try_iter() {
                match l {
                    Local::Exited {
                        host,
                        island,
                        clean,
                        how,
                    } => {
                        ended.push((island, format!("{how} on host {}", r.map.name(host)), clean));
                    }
                    Local::Health {
                        host,
                        workers_restarted,
                        workers_down,
                        note,
                    } => {
                        if let Some(x) = remote_restarts.get_mut(host as usize) {
                            *x = workers_restarted;
                        }
                        display.note(format!(
                            "host {}: {note} ({workers_down} sim-worker(s) down)",
                            r.map.name(host)
                        ));
                    }
                    Local::Report(_) | Local::Control(_) => {}
                }
            }
            for ev in r.events.try_iter() {
                match ev {
                    NetEvent::HostDown(h)
                        if h != r.map.coordinator && unreachable[h as usize].is_none() =>
                    {
                        unreachable[h as usize] = Some(Instant::now());
                        let then = if opts.deterministic {
                            "the run waits for its migrants, and gives its islands up after"
                        } else {
                            "the others go on; its islands are given up after"
                        };
                        display.note(format!(
                            "host {} is unreachable (its lease expired); {then} {} s",
                            r.map.name(h),
                            grace.as_secs_f64()
                        ));
                    }
                    NetEvent::HostUp(h)
                        if h != r.map.coordinator && unreachable[h as usize].take().is_some() =>
                    {
                        display.note(format!(
                            "host {} is reachable again; the run goes on",
                            r.map.name(h)
                        ));
                    }
                    _ => {}
                }
            }
            for (h, since) in unreachable.iter_mut().enumerate() {
                if since.is_some_and(|t| t.elapsed() >= grace) {
                    *since = None;
                    lost_hosts.push(h as u32);
                }
            }
        }
        for h in lost_hosts {
            let Some(r) = &c.remote else { break };
            let name = r.map.name(h).to_string();
            let its = r.map.islands_of(h);
            display.note(format!(
                "host {name} lost (unreachable for {} s): its islands {its:?} are given up; the run goes on",
                grace.as_secs_f64()
            ));
            faults.hosts_lost.push(name.clone());
            for i in its {
                if running[i as usize] {
                    ended.push((i, format!("host {name} lost"), false));
                }
            }
        }
        for (i, how, clean) in ended {
            if !running.get(i as usize).copied().unwrap_or(false) {
                continue;
            }
            running[i as usize] = false;
            if !clean && !tracker.is_lost(i) {
                display.note(format!(
                    "island {i} died ({how}); the others go on without it"
                ));
                faults.islands_lost.push(i);
                let _ = tracker.lost(i);
                c.order(ControlKind::IslandLost, i, 0);
            }
        }
        if !running.iter().any(|&r| r) && !tracker.all_done() {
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
            if !c.host.workers_running()
                && !c.host.islands.is_empty()
                && stop.is_none()
                && c.host.restarts >= MAX_RESTARTS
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
    drain_bests(&mut c.bests, c.host.layout.run_id, &mut tracker)?;
    for r in latest.iter().flatten() {
        faults.plans_retried += r.retried;
        faults.plans_quarantined += r.quarantined;
        faults.late_results += r.late_results;
        faults.undelivered += r.undelivered;
        faults.migrants_sent += r.migrants_sent;
        faults.migrants_accepted += r.migrants_accepted;
        faults.migrants_refused += r.migrants_refused;
    }
    faults.workers_restarted += remote_restarts.iter().sum::<u32>();
    if let Some(r) = &c.remote {
        faults.network = Some(NetFaults {
            received: r.net.received(),
            refused: r.net.refused(),
            resent: r.net.stats.resent.load(Ordering::Relaxed),
            duplicates: r.net.stats.duplicates.load(Ordering::Relaxed),
        });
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
        workers: opts
            .cluster
            .as_ref()
            .map_or(opts.workers, |rf| rf.hosts.iter().map(|h| h.workers).sum()),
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

fn drain_reports(
    reports: &mut ReportSubscriber,
    run: u64,
) -> anyhow::Result<Vec<(ReportKind, ipc::Report)>> {
    let mut out = Vec::new();
    while let Some(s) = reports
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

fn drain_bests(
    bests: &mut PlanSubscriber,
    run: u64,
    tracker: &mut RunTracker,
) -> anyhow::Result<()> {
    while let Some(s) = bests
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
