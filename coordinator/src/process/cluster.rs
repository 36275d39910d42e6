//! The coordinator of a run of island processes: starts its host's sim-workers and islands (and,
//! with a run file, asks every other host's agent to start theirs), watches them (exits,
//! restarts of dead workers, lost islands, unreachable and lost hosts) and gathers the best
//! plan. The decisions are the pure [`RunSupervisor`]'s; this module is the processes and the
//! transport around it: it turns what it sees into [`RunEvent`]s and carries out the orders.

use crate::decide::supervise::{Deadlines, Hosts, Order, RunEvent, RunSupervisor, Side};
use crate::formats::runfile::HostMap;
use crate::formats::runfile::RunFile;
use crate::process::agent::StartRun;
use crate::process::bridge::{Bridge, BridgeSpec, Local};
use crate::process::host::{HostProcs, Role, START_TICK, START_TIMEOUT};
use crate::process::hostlinks::{self as net, Net, NetEvent};
use crate::process::run_error::RunError;
use crate::run::outcome::Outcome;
use crate::run::outcome::{Faults, IncrementalFigures, NetFaults};
use crate::run::prepared::Prepared;
use crate::run::view::RunView;
use selfplan_island::{IslandSpec, Member, SearchSpec};
use selfplan_proto::services::{self as ipc, IpcError, PlanSubscriber, ReportSubscriber};
use selfplan_proto::wire::envelope::Body;
use selfplan_proto::wire::{Control, ControlKind, Report, ReportKind};
use selfplan_proto::{Layout, MessageKind, ModuleId, PlanRules, Wake, check_plan};
use selfplan_sim::{Evaluator, IncrementalSpec, Simulator, WorkerSpec};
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
    /// An island silent this long is given up as lost; `None` waits for it (and says so).
    pub island_deadline: Option<Duration>,
    pub crash_modulo: Option<u64>,
    /// How sim-workers evaluate.
    pub incremental: selfplan_sim::IncrementalSpec,
    /// Across the hosts of this run file (this host is its first).
    pub cluster: Option<RunFile>,
    /// Checkpoints to write, composed of the islands' saved states.
    pub checkpoint: Option<crate::formats::checkpoint::Saver>,
    /// The checkpoint this run continues.
    pub resume: Option<crate::formats::checkpoint::Checkpoint>,
}

const TICK: Duration = Duration::from_millis(50);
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
    fn order(&self, c: Control) {
        let kind = c.kind_for(self.host.layout.run_id);
        self.host.order(c);
        if let Some(r) = &self.remote
            && !matches!(kind, Some(ControlKind::WorkerLost | ControlKind::WorkerUp))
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
            self.order(Control::new(
                self.host.layout.run_id,
                ControlKind::Shutdown,
                0,
                0,
            ));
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
    (island_spec, worker_spec): (&IslandSpec, &WorkerSpec),
    resume: Option<&crate::formats::checkpoint::Checkpoint>,
    view: &mut dyn RunView,
) -> Result<Remote, RunError> {
    let me = &rf.hosts[0];
    let session = net::open(net::zenoh_config(rf, me)?)?;
    let map = HostMap::new(&layout.run, layout.run_id, rf);
    let key = rf.load_key()?;
    let (net, inbox) = Net::join(session.clone(), map.clone(), 0, key.clone())?;
    let bridge = Bridge::start(
        BridgeSpec {
            state_dir: Some(crate::process::rundir::RunDir::path_of(&layout.run)?),
            ..BridgeSpec::for_host(island_spec, &map, 0, Side::Coordinator)
        },
        Arc::clone(&net),
        inbox.envelopes,
    )?;
    let agents: Vec<String> = rf.hosts[1..].iter().map(|h| h.name.clone()).collect();
    view.note(&format!(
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
            resume: resume.map_or_else(Vec::new, |ck| {
                let mine = map.islands_of(k as u32);
                ck.islands
                    .iter()
                    .filter(|i| mine.contains(&i.id()))
                    .cloned()
                    .collect()
            }),
        };
        let bytes = postcard::to_stdvec(&start).map_err(|source| RunError::Encode {
            what: "the start order",
            source,
        })?;
        let answer = net::ask_agent(&session, &h.name, bytes, START_TIMEOUT, key.as_deref())?;
        view.note(&format!(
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
    p: &Prepared,
    search: &SearchSpec,
    opts: &ClusterOptions,
    interrupted: &Arc<AtomicBool>,
    view: &mut dyn RunView,
) -> Result<Outcome, RunError> {
    let started = Instant::now();
    let sim = &p.sim;
    let islands = search.islands;
    let (local_islands, workers): (Vec<u32>, u32) = match &opts.cluster {
        Some(rf) => (rf.hosts[0].island_ids().collect(), rf.hosts[0].workers),
        None => ((0..islands).collect(), opts.workers),
    };
    let layout = Layout {
        run: opts.run.clone(),
        run_id: selfplan_proto::run_id(&opts.run),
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
        checkpoint_every: opts.checkpoint.as_ref().map(|c| c.every),
        resume: opts.resume.is_some(),
        state_dir: None,
    };
    let rules = island_spec.plan_rules();
    // Best plans are simulated again here: from kept states of earlier bests (their own store,
    // a quarter of a worker's), unless every plan is to be simulated from the start.
    let verifier = Evaluator::new(IncrementalSpec {
        bound: opts.incremental.bound / 4,
        check: false,
        ..opts.incremental
    });
    let worker_spec = WorkerSpec {
        layout: layout.clone(),
        rules: rules.clone(),
        recipe: p.recipe.clone(),
        crash_modulo: opts.crash_modulo,
        incremental: opts.incremental,
        parent: 0,
    };
    let host = HostProcs::new(
        layout.clone(),
        &opts.run,
        local_islands.clone(),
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
            (&island_spec, &worker_spec),
            opts.resume.as_ref(),
            view,
        )?);
    }
    if let Some(ck) = &opts.resume {
        c.host.write_resume(&ck.islands)?;
    }
    // The islands' reports that arrive while the workers start, for the run's first events.
    let mut early: Vec<(ReportKind, Report)> = Vec::new();
    {
        let Cluster { host, reports, .. } = &mut c;
        let run = layout.run_id;
        host.start(
            || {
                let mut up = Vec::new();
                for (k, r) in drain_reports(reports, run)? {
                    if k == ReportKind::WorkerReady {
                        up.push(r.from);
                    } else {
                        early.push((k, r));
                    }
                }
                Ok(up)
            },
            || Ok(ipc::wait_for_wake(&listener, START_TICK)?),
        )?;
    }
    let hosts = c.remote.as_ref().map(|r| Hosts {
        names: r.map.names.clone(),
        islands: (0..r.map.hosts()).map(|h| r.map.islands_of(h)).collect(),
        coordinator: r.map.coordinator,
        grace_s: r.map.grace_s,
    });
    let mut sup = RunSupervisor::new(
        islands,
        !local_islands.is_empty(),
        workers,
        search.stop,
        opts.deterministic,
        hosts,
        Deadlines {
            worker: opts.worker_deadline.as_secs_f64(),
            island: opts.island_deadline.map(|d| d.as_secs_f64()),
        },
    );
    if let Some(ck) = &opts.resume {
        sup.resume_from(
            ck.generation,
            &ck.islands,
            ck.history.clone(),
            ck.first_success,
        );
    }
    let run = layout.run_id;
    let mut first_generation = None;
    let mut saved = Saved::default();
    while !sup.is_done() {
        let mut events: Vec<RunEvent> = std::mem::take(&mut early)
            .into_iter()
            .chain(drain_reports(&mut c.reports, run)?)
            .map(|(kind, r)| RunEvent::Report(kind, r))
            .collect();
        if first_generation.is_none()
            && events
                .iter()
                .any(|e| matches!(e, RunEvent::Report(ReportKind::Progress, _)))
        {
            first_generation = Some(Instant::now());
        }
        events.extend(drain_bests(&mut c.bests, &rules, sim, &verifier)?);
        for (role, how) in c.host.reap() {
            events.push(match role {
                Role::Worker(worker) => RunEvent::WorkerExited { worker, how },
                Role::Island(island) => RunEvent::IslandExited { island, how },
            });
        }
        if let Some(r) = &c.remote {
            for l in r.bridge.local.try_iter() {
                match l {
                    Local::Exited {
                        host,
                        island,
                        clean,
                        how,
                    } => events.push(RunEvent::RemoteIslandExited {
                        host,
                        island,
                        clean,
                        how,
                    }),
                    Local::Health {
                        host,
                        workers_restarted,
                        workers_down,
                        note,
                    } => events.push(RunEvent::RemoteHealth {
                        host,
                        workers_restarted,
                        workers_down,
                        note,
                    }),
                    Local::Report(..) | Local::Control(_) => {}
                }
            }
            for ev in r.events.try_iter() {
                events.push(match ev {
                    NetEvent::HostDown(h) => RunEvent::HostDown(h),
                    NetEvent::HostUp(h) => RunEvent::HostUp(h),
                });
            }
        }
        events.push(RunEvent::Tick {
            elapsed: started.elapsed().as_secs_f64(),
            interrupted: interrupted.load(Ordering::SeqCst),
        });
        for ev in events {
            let done_saving = match &ev {
                RunEvent::Report(ReportKind::Saved, r) => Some((r.from, r.generation)),
                _ => None,
            };
            for order in sup.on(ev) {
                carry_out(&mut c, &order, view)?;
            }
            if let (Some((island, g)), Some(saver)) = (done_saving, &opts.checkpoint)
                && let Some(e) =
                    saved.on_saved(island, g, islands, saver, &mut sup, c.host.dir(), started)
            {
                view.note(&e);
            }
        }
        let summary = sup.summary();
        view.islands(sup.latest(), &summary);
        if !sup.is_done() {
            ipc::wait_for_wake(&listener, TICK)?;
        }
    }
    let decided = Some(Instant::now());
    c.stop_all();
    view.finish();
    // Whatever arrived before the processes exited.
    for ev in drain_bests(&mut c.bests, &rules, sim, &verifier)? {
        sup.on(ev);
    }
    let network = c.remote.as_ref().map(|r| NetFaults {
        received: r.net.received(),
        refused: r.net.refused(),
        resent: r.net.stats.resent.load(Ordering::Relaxed),
        duplicates: r.net.stats.duplicates.load(Ordering::Relaxed),
    });
    let f = sup.figures();
    Ok(Outcome {
        islands,
        history: f.history,
        improvements: f.improvements,
        first_success: f.first_success,
        best: f.best,
        best_island: f.best_island,
        reason: f.reason,
        generations: f.generations,
        evaluations: f.evaluations,
        simulations: f.simulations,
        modules: f.modules,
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
        faults: Some(Faults {
            network,
            ..f.faults
        }),
        incremental: IncrementalFigures {
            enabled: opts.incremental.enabled,
            modules_applied: f.modules_applied,
            plans_resumed: f.plans_resumed,
            store_bytes_max: f.store_bytes_max,
            store_bound: if opts.incremental.enabled {
                opts.incremental.bound as u64
            } else {
                0
            },
        },
        first_generation,
        decided,
    })
}

/// The islands' saved states of each generation, until every island's is in and the
/// checkpoint is written.
#[derive(Debug, Default)]
struct Saved {
    by_generation: std::collections::BTreeMap<u64, std::collections::BTreeSet<u32>>,
    /// The latest generation checkpointed.
    written: u64,
}

impl Saved {
    /// Island `island` saved its state after generation `g`: once every island has, the
    /// checkpoint of `g` is composed and written (unless the run stops by `g`) and the states
    /// of `g` and before are removed. Returns what went wrong, for the view.
    #[allow(clippy::too_many_arguments)]
    fn on_saved(
        &mut self,
        island: u32,
        g: u64,
        islands: u32,
        saver: &crate::formats::checkpoint::Saver,
        sup: &mut RunSupervisor,
        dir: &std::path::Path,
        started: Instant,
    ) -> Option<String> {
        if g <= self.written {
            return None;
        }
        let set = self.by_generation.entry(g).or_default();
        set.insert(island);
        if set.len() < islands as usize {
            return None;
        }
        let done: Vec<u64> = self.by_generation.range(..=g).map(|(&k, _)| k).collect();
        self.by_generation.retain(|&k, _| k > g);
        self.written = g;
        let result = if sup.stops_by(g) {
            Ok(())
        } else {
            let states: Result<Vec<selfplan_island::Island>, String> = (0..islands)
                .map(|i| {
                    let path = selfplan_island::spec::saved_state_file(dir, i, g);
                    let bytes =
                        std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))?;
                    postcard::from_bytes(&bytes).map_err(|e| format!("{}: {e}", path.display()))
                })
                .collect();
            let (history, first) = sup.history(g);
            states.and_then(|s| saver.save(g, &s, &history, first, started.elapsed().as_secs_f64()))
        };
        for k in done {
            for i in 0..islands {
                let _ = std::fs::remove_file(selfplan_island::spec::saved_state_file(dir, i, k));
            }
        }
        result.err()
    }
}

/// Carries out one of the supervisor's orders.
fn carry_out(c: &mut Cluster, order: &Order, view: &mut dyn RunView) -> Result<(), RunError> {
    let run = c.host.layout.run_id;
    if let Some(control) = order.control(run) {
        c.order(control);
        return Ok(());
    }
    match order {
        Order::RestartWorker(w) => c.host.restart_worker(*w)?,
        Order::KillWorker(w) => c.host.kill(Role::Worker(*w)),
        // An island of another host is given up all the same (nobody waits for it).
        Order::KillIsland(i) => c.host.kill(Role::Island(*i)),
        Order::Log(msg) => view.note(msg),
        // The rest are controls (sent above), the end of the loop (`ShutDown`), a host whose
        // islands the supervisor has given up (its link stays, in case it returns), or agents'.
        _ => {}
    }
    Ok(())
}

fn drain_reports(
    reports: &mut ReportSubscriber,
    run: u64,
) -> Result<Vec<(ReportKind, Report)>, RunError> {
    let mut out = Vec::new();
    while let Some(s) = reports
        .receive()
        .map_err(IpcError::port("report receive"))?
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

/// The best plans that arrived, as events: each checked like any received plan and simulated
/// again, so a plan competes for the run's result with the fitness the coordinator's own
/// simulator gives it (a forged or wrong one is refused and logged).
fn drain_bests(
    bests: &mut PlanSubscriber,
    rules: &PlanRules,
    sim: &Simulator,
    verifier: &Evaluator,
) -> Result<Vec<RunEvent>, RunError> {
    let mut out = Vec::new();
    while let Some(s) = bests.receive().map_err(IpcError::port("best receive"))? {
        let h = *s.user_header();
        let genes = s.payload().to_vec();
        drop(s);
        if let Err(why) = check_plan(&h, &genes, MessageKind::Best, rules) {
            tracing::warn!(
                island = h.island,
                reason = why.name(),
                "refused a best-plan report: {why}"
            );
            continue;
        }
        let plan: Vec<ModuleId> = genes.into_iter().map(ModuleId).collect();
        let claimed = h.evaluation();
        // Through the coordinator's own store: an island's successive bests share prefixes.
        let eval = verifier.evaluate(sim, &plan).0.evaluation;
        if !eval.same_bits(&claimed) {
            tracing::warn!(
                island = h.island,
                reason = "fitness",
                "refused a best-plan report: it claims fitness {} ({} executed), simulated here {} ({} executed)",
                claimed.fitness,
                claimed.executed,
                eval.fitness,
                eval.executed
            );
            continue;
        }
        out.push(RunEvent::Best {
            island: h.island,
            generation: h.generation,
            member: Member { plan, eval },
        });
    }
    Ok(out)
}
