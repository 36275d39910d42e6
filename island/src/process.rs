//! The island process (feature `process`): one GA population as a process. Sends its batches to
//! the sim-workers over iceoryx2, takes their results, evolves, exchanges migrants with its
//! neighbours at generation barriers and reports progress and improvements to the coordinator.
//! Started by `selfplan plan`, not by hand: the coordinator runs its own executable under the
//! name [`ISLAND_NAME`], and the `selfplan-island` binary is this code on its own. Exit codes:
//! those of [`selfplan_proto::child`].

use crate::{
    Arrivals, Assignment, Dispatch, GaError, Island, IslandSpec, Member, MigrantRefusal, Verdict,
};
use selfplan_proto::child::{self, SignalError};
use selfplan_proto::plan_hash_ids;
use selfplan_proto::services::{
    self as ipc, ControlSubscriber, IpcError, PlanPublisher, PlanSubscriber, ReportPublisher,
    ResultSubscriber, WakeListener, WakeNotifier,
};
use selfplan_proto::wire::{Control, ControlKind, Report, ReportKind};
use selfplan_proto::{MessageKind, PROTOCOL_VERSION, PlanHeader, Wake};
use std::collections::BTreeMap;
use std::io::Write as _;
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// How often a waiting island looks at its deadlines and its parent.
const TICK: Duration = Duration::from_millis(100);
/// How soon an island looks again whether every sim-worker is up, at start-up (doubling up to
/// [`START_TICK_MAX`]; the coordinator also wakes the islands once every worker is ready).
const START_TICK: Duration = Duration::from_millis(1);
const START_TICK_MAX: Duration = Duration::from_millis(20);
/// An island that has reported nothing for this long says it is alive.
const ALIVE_EVERY: Duration = Duration::from_secs(1);
/// A progress report that says nothing new (no better plan since the last wake-up) wakes the
/// coordinator at most this often; it is read at the next wake-up. Every other report wakes it
/// at once. (A wake-up a generation per island cost the coordinator about 80 us each, and took
/// a core from a worker on a small machine.)
const PROGRESS_WAKE_EVERY: Duration = Duration::from_millis(20);

/// What the island process's spec file holds: its island's orders, and the sim-workers' spec,
/// from which it builds the simulator that checks every migrant it receives.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct IslandProcessSpec {
    pub island: IslandSpec,
    pub check: selfplan_sim::WorkerSpec,
}

/// The name the process runs under (its `argv[0]`).
pub const ISLAND_NAME: &str = "selfplan-island";

/// Why an island process stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum IslandError {
    #[error("--island {id}: the run has {islands} islands")]
    NoSuchIsland { id: u32, islands: u32 },
    #[error(transparent)]
    Signal(#[from] SignalError),
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error(transparent)]
    Ga(#[from] GaError),
    #[error("cannot build the simulator that checks migrants")]
    Simulator(#[source] selfplan_sim::SimError),
    #[error("cannot write the island log {path}: {source}")]
    Log {
        path: std::path::PathBuf,
        source: std::io::Error,
    },
    #[error("cannot resume from {path}: {why}")]
    Resume {
        path: std::path::PathBuf,
        why: String,
    },
}

/// The saved state island `id` resumes from (the coordinator wrote it from a checkpoint).
fn load_resume(spec: &IslandSpec, id: u32) -> Result<Island, IslandError> {
    let dir = spec
        .state_dir
        .as_deref()
        .unwrap_or(std::path::Path::new("."));
    let path = crate::spec::resume_file(dir, id);
    let bad = |why: String| IslandError::Resume {
        path: path.clone(),
        why,
    };
    let bytes = std::fs::read(&path).map_err(|e| bad(e.to_string()))?;
    let island: Island = postcard::from_bytes(&bytes).map_err(|e| bad(e.to_string()))?;
    if island.id() != id
        || *island.params() != spec.search.ga
        || island.genes() != spec.search.genes
    {
        return Err(bad(format!(
            "the state of island {} with other settings, for island {id}",
            island.id()
        )));
    }
    Ok(island)
}

/// The process's entry, with its command line (`args[0]` is the program name).
pub fn main(args: Vec<std::ffi::OsString>) -> ExitCode {
    child::child_main(
        ISLAND_NAME,
        "One island of a selfplan run (started by `selfplan plan`)",
        "island",
        args,
        |spec: IslandProcessSpec, id| run(spec.island, &spec.check, id),
    )
}

/// Where the island is in its generation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    Evaluating,
    /// Generation completed; waiting for this generation's migrants.
    Barrier(u64),
    /// Stopped evolving; waiting for Shutdown.
    Finished,
}

struct Ports {
    work: Vec<PlanPublisher>,
    /// The workers' `work/<w>` services, to see at start-up when each worker has subscribed.
    work_services: Vec<selfplan_proto::services::PlanPorts>,
    work_wake: Vec<WakeNotifier>,
    results: ResultSubscriber,
    inbox: PlanSubscriber,
    outbox: BTreeMap<u32, (PlanPublisher, WakeNotifier)>,
    best: PlanPublisher,
    report: ReportPublisher,
    coordinator: WakeNotifier,
    control: ControlSubscriber,
}

#[derive(Default)]
struct Counters {
    sent: u64,
    accepted: u64,
    refused: u64,
    undelivered: u64,
}

struct Proc {
    spec: IslandSpec,
    id: u32,
    island: Island,
    ports: Ports,
    dispatch: Dispatch,
    arrivals: Arrivals,
    phase: Phase,
    stop_at: Option<u64>,
    stop_now: bool,
    last_best: Option<(u64, u64)>,
    counters: Counters,
    log: Option<std::io::BufWriter<std::fs::File>>,
    epoch: Instant,
    lost_islands: Vec<u32>,
    /// Modules simulated for this island's accepted results.
    modules: u64,
    /// Of those, the modules the workers applied (the rest resumed from kept states), and the
    /// plans that resumed.
    applied: u64,
    resumed: u64,
    /// Which worker simulated each current member (by plan hash): its children go there.
    simulated_by: std::collections::HashMap<u64, u32>,
    /// The plans of the batch being evaluated (index = position in the dispatch).
    batch: Vec<selfplan_proto::Plan>,
    /// Migrants not yet delivered (their island not subscribed yet, or its buffer full).
    outgoing: std::collections::VecDeque<(PlanHeader, Vec<u16>)>,
    waiting_logged: bool,
    /// Simulates received migrants again (through its own store: migrants of a sender share
    /// prefixes).
    sim: selfplan_sim::Simulator,
    verifier: selfplan_sim::Evaluator,
    /// When this island last reported to the coordinator.
    reported: Instant,
    /// When this island last woke the coordinator.
    woke_coordinator: Option<Instant>,
    /// A better plan went to the coordinator since it was last woken.
    news: bool,
}

fn run(spec: IslandSpec, check: &selfplan_sim::WorkerSpec, id: u32) -> Result<(), IslandError> {
    let layout = spec.layout.clone();
    if id >= layout.islands {
        return Err(IslandError::NoSuchIsland {
            id,
            islands: layout.islands,
        });
    }
    let sim = check.simulator().map_err(IslandError::Simulator)?;
    let term = child::termination_flag()?;
    let node = ipc::create_node(&format!("selfplan-island-{id}"))?;
    let mut work = Vec::new();
    let mut work_services = Vec::new();
    let mut work_wake = Vec::new();
    for w in 0..layout.workers {
        let service = layout.work(&node, w)?;
        work.push(service.publisher()?);
        work_services.push(service);
        work_wake.push(layout.wake(&node, Wake::Worker(w))?.notifier()?);
    }
    let topology = &spec.search.migration.topology;
    let mut outbox = BTreeMap::new();
    for to in topology.neighbours(id, layout.islands) {
        let p = layout.inbox(&node, to)?.publisher()?;
        let n = layout.wake(&node, Wake::Island(to))?.notifier()?;
        outbox.insert(to, (p, n));
    }
    let senders: Vec<u32> = (0..layout.islands)
        .filter(|&f| topology.neighbours(f, layout.islands).contains(&id))
        .collect();
    let ports = Ports {
        work,
        work_services,
        work_wake,
        results: layout.results(&node, id)?.subscriber()?,
        inbox: layout.inbox(&node, id)?.subscriber()?,
        outbox,
        best: layout.best(&node)?.publisher()?,
        report: layout.report(&node)?.publisher()?,
        coordinator: layout.wake(&node, Wake::Coordinator)?.notifier()?,
        control: layout.control(&node)?.subscriber()?,
    };
    let listener: WakeListener = layout.wake(&node, Wake::Island(id))?.listener()?;
    let ga = spec.search.ga;
    let island = if spec.resume {
        // Saved between generations: it breeds its next one first, as it would have.
        let mut island = load_resume(&spec, id)?;
        island.breed();
        island
    } else {
        let mut island = Island::new(id, spec.search.seed, ga, spec.search.genes.clone())?;
        island.warm_start(spec.search.seed, &spec.search.warm);
        island
    };
    let rules = spec.plan_rules();
    let log_path = spec
        .log_dir
        .as_ref()
        .map(|dir| dir.join(format!("island-{id}.jsonl")));
    let log = match &log_path {
        Some(path) => {
            let f = std::fs::File::create(path).map_err(|source| IslandError::Log {
                path: path.clone(),
                source,
            })?;
            Some(std::io::BufWriter::new(f))
        }
        None => None,
    };
    let mut p = Proc {
        dispatch: Dispatch::new(
            layout.workers,
            spec.max_tries,
            Duration::from_millis(spec.worker_deadline_ms),
        ),
        arrivals: Arrivals::new(rules, senders),
        spec,
        id,
        island,
        ports,
        phase: Phase::Evaluating,
        stop_at: None,
        stop_now: false,
        last_best: None,
        counters: Counters::default(),
        log,
        epoch: Instant::now(),
        lost_islands: Vec::new(),
        batch: Vec::new(),
        modules: 0,
        applied: 0,
        resumed: 0,
        simulated_by: std::collections::HashMap::new(),
        outgoing: std::collections::VecDeque::new(),
        waiting_logged: false,
        sim,
        verifier: selfplan_sim::Evaluator::new(selfplan_sim::IncrementalSpec {
            bound: check.incremental.bound / 4,
            check: false,
            ..check.incremental
        }),
        reported: Instant::now(),
        woke_coordinator: None,
        news: false,
    };
    let parent = p.spec.parent;
    let g0 = p.island.generation();
    if g0 > 0 {
        // Resumed: the counters go on from the saved state, and the coordinator learns the
        // best plan so far (its record of bests starts now).
        p.modules = p.island.modules();
        p.report_best(g0);
    }
    p.batch = p.island.batch();
    p.dispatch.start(g0, &p.batch);
    // Started beside the sim-workers: the first plans wait until every worker has subscribed
    // to its work (a plan published before would reach nobody).
    let mut workers_up = false;
    let mut look_again = START_TICK;
    loop {
        if term.load(Ordering::SeqCst) {
            tracing::info!(island = id, "terminated by signal");
            break;
        }
        if child::parent_gone(parent) {
            tracing::warn!(island = id, "the coordinator is gone; exiting");
            break;
        }
        if !workers_up {
            workers_up = p.ports.work_services.iter().all(|s| s.subscribers() > 0);
            if !workers_up {
                if p.drain_control()? == Flow::Exit {
                    break;
                }
                // Woken when the last worker is ready; meanwhile looking less and less often,
                // so that many islands do not take the cores from the workers starting.
                ipc::wait_for_wake(&listener, look_again)?;
                look_again = (look_again * 2).min(START_TICK_MAX);
                continue;
            }
        }
        if p.step()? == Flow::Exit {
            break;
        }
        if p.reported.elapsed() >= ALIVE_EVERY {
            let g = p.island.generation();
            p.report(ReportKind::IslandAlive, g);
        }
        ipc::wait_for_wake(&listener, TICK)?;
    }
    if let (Some(log), Some(path)) = (&mut p.log, log_path) {
        log.flush()
            .map_err(|source| IslandError::Log { path, source })?;
    }
    Ok(())
}

/// Microseconds since the Unix epoch, for the migration log's timestamps (one clock for every
/// process of a machine, so a sent and an arrived line give the migrant's latency).
fn unix_micros() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_micros()).unwrap_or(u64::MAX))
}

#[derive(PartialEq, Eq)]
enum Flow {
    Continue,
    Exit,
}

impl Proc {
    fn now(&self) -> Duration {
        self.epoch.elapsed()
    }

    fn run_id(&self) -> u64 {
        self.spec.layout.run_id
    }

    fn log(&mut self, value: serde_json::Value) {
        if let Some(log) = &mut self.log
            && let Err(e) = writeln!(log, "{value}")
        {
            tracing::error!(island = self.id, "cannot write the island log: {e}");
            self.log = None;
        }
    }

    /// Handles whatever arrived, then advances as far as it can.
    fn step(&mut self) -> Result<Flow, IslandError> {
        if self.drain_control()? == Flow::Exit {
            return Ok(Flow::Exit);
        }
        self.drain_results()?;
        self.drain_inbox()?;
        if !self.outgoing.is_empty() {
            self.send_outgoing();
        }
        let now = self.now();
        for w in self.dispatch.check_deadlines(now) {
            tracing::warn!(
                island = self.id,
                worker = w,
                "worker silent past the deadline: its plans go to the others"
            );
            self.log(serde_json::json!({"event": "worker", "island": self.id, "worker": w, "status": "hung"}));
        }
        loop {
            let g = self.island.generation();
            let told = self.stop_now || self.stop_at.is_some_and(|s| g >= s);
            if self.phase == Phase::Evaluating && told {
                // The batch under way is past the end of the run: drop it.
                self.finish()?;
            }
            match self.phase {
                Phase::Finished => return Ok(Flow::Continue),
                Phase::Evaluating => {
                    self.send_assignments()?;
                    let Some(results) = self.dispatch.take_results() else {
                        return Ok(Flow::Continue);
                    };
                    self.island.complete(results)?;
                    let g = self.island.generation();
                    let migrates =
                        self.spec.layout.islands > 1 && self.spec.search.migration.due(g);
                    if migrates {
                        self.emigrate(g)?;
                        self.phase = Phase::Barrier(g);
                    } else {
                        self.after_generation(g)?;
                    }
                }
                Phase::Barrier(g) => {
                    if self.spec.deterministic {
                        if self.stop_at.is_some_and(|s| s < g) || self.stop_now {
                            // The run ended before this barrier: nobody sends its migrants.
                            self.finish()?;
                            continue;
                        }
                        if !self.arrivals.missing(g).is_empty() {
                            return Ok(Flow::Continue);
                        }
                        let migrants = self.arrivals.take(g);
                        self.immigrate(g, migrants);
                    } else {
                        let migrants = self.arrivals.take_up_to(g);
                        self.immigrate(g, migrants);
                    }
                    self.after_generation(g)?;
                }
            }
        }
    }

    fn drain_control(&mut self) -> Result<Flow, IslandError> {
        let run = self.run_id();
        while let Some(sample) = self
            .ports
            .control
            .receive()
            .map_err(IpcError::port("control receive"))?
        {
            let c: Control = *sample.payload();
            let now = self.now();
            match c.kind_for(run) {
                Some(ControlKind::Shutdown) => return Ok(Flow::Exit),
                Some(ControlKind::StopAt) => {
                    self.stop_at = Some(self.stop_at.map_or(c.value, |s| s.min(c.value)));
                }
                Some(ControlKind::StopNow) => self.stop_now = true,
                Some(ControlKind::WorkerLost) => {
                    // What the worker answered before it died is in the results queue (it was
                    // published before the coordinator saw the death): take it first, so only
                    // plans it never answered go back, and the first of those is the one it was on.
                    self.drain_results()?;
                    let n = self.dispatch.worker_lost(c.target, c.value != 0);
                    tracing::info!(
                        island = self.id,
                        worker = c.target,
                        resent = n,
                        "worker lost"
                    );
                    self.log(serde_json::json!({"event": "worker", "island": self.id, "worker": c.target, "status": "lost", "taken_back": n}));
                }
                Some(ControlKind::WorkerUp) => self.dispatch.worker_up(c.target, now),
                Some(ControlKind::IslandLost) => {
                    self.arrivals.sender_lost(c.target);
                    self.ports.outbox.remove(&c.target);
                    self.lost_islands.push(c.target);
                    self.log(serde_json::json!({"event": "island_lost", "island": self.id, "lost": c.target}));
                }
                None => tracing::warn!(
                    island = self.id,
                    "ignored a control message of another run or protocol"
                ),
            }
        }
        Ok(Flow::Continue)
    }

    fn drain_results(&mut self) -> Result<(), IslandError> {
        let run = self.run_id();
        while let Some(sample) = self
            .ports
            .results
            .receive()
            .map_err(IpcError::port("results receive"))?
        {
            let r = *sample.payload();
            drop(sample);
            if !selfplan_proto::wire::result_is_for(&r, run) || r.island != self.id {
                tracing::warn!(
                    island = self.id,
                    "ignored a result of another run, protocol or island"
                );
                continue;
            }
            let now = self.now();
            let eval = r.evaluation();
            let cost = eval.modules_simulated();
            let verdict =
                self.dispatch
                    .accept(r.generation, r.index, r.attempt, r.worker, eval, now);
            if verdict == Verdict::Accepted {
                self.modules += cost;
                self.applied += u64::from(r.applied);
                self.resumed += u64::from(r.resumed_at > 0);
                if let Some(plan) = self.batch.get(r.index as usize) {
                    self.simulated_by.insert(plan_hash_ids(plan), r.worker);
                }
            } else {
                tracing::debug!(
                    island = self.id,
                    ?verdict,
                    index = r.index,
                    "result dropped"
                );
            }
        }
        Ok(())
    }

    fn drain_inbox(&mut self) -> Result<(), IslandError> {
        while let Some(sample) = self
            .ports
            .inbox
            .receive()
            .map_err(IpcError::port("inbox receive"))?
        {
            let header = *sample.user_header();
            let genes: Vec<u16> = sample.payload().to_vec();
            drop(sample);
            let (sim, verifier) = (&self.sim, &self.verifier);
            match self.arrivals.offer(&header, &genes, &mut |plan| {
                verifier.evaluate(sim, plan).0.evaluation
            }) {
                Ok(()) => {
                    if self.log.is_some() {
                        self.log(serde_json::json!({
                            "event": "arrived", "from": header.island, "to": self.id,
                            "generation": header.generation, "rank": header.rank,
                            "plan_hash": header.plan_hash, "t_us": unix_micros(),
                        }));
                    }
                }
                Err(why) => self.refused(&header, &genes, &why),
            }
        }
        Ok(())
    }

    fn refused(&mut self, h: &PlanHeader, genes: &[u16], why: &MigrantRefusal) {
        self.counters.refused += 1;
        tracing::warn!(
            island = self.id,
            from = h.island,
            generation = h.generation,
            reason = why.name(),
            "migrant refused: {why}"
        );
        let fitness = if h.fitness.is_finite() {
            serde_json::json!(h.fitness)
        } else {
            serde_json::json!(h.fitness.to_string())
        };
        self.log(serde_json::json!({
            "event": "received", "from": h.island, "to": self.id, "generation": h.generation,
            "rank": h.rank, "plan_hash": selfplan_proto::plan_hash(genes), "fitness": fitness,
            "len": genes.len(), "accepted": false, "reason": why.name(), "detail": why.to_string(),
        }));
    }

    fn send_assignments(&mut self) -> Result<(), IslandError> {
        let now = self.now();
        let assignments = self.dispatch.assign(now);
        if assignments.is_empty() {
            return Ok(());
        }
        let generation = self.dispatch.generation();
        let mut woken = vec![false; self.ports.work.len()];
        for a in assignments {
            let Some(plan) = self.batch.get(a.index as usize) else {
                continue;
            };
            // Length and hash are set by the send.
            let header = PlanHeader {
                index: a.index,
                attempt: a.attempt,
                ..PlanHeader::new(
                    MessageKind::Evaluate,
                    self.run_id(),
                    self.id,
                    generation,
                    0.0,
                    0,
                    &[],
                )
            };
            match ipc::send_plan_ids(&self.ports.work[a.worker as usize], header, plan) {
                Ok(0) => self.undelivered(a, "no subscriber"),
                Ok(_) => woken[a.worker as usize] = true,
                Err(e) => self.undelivered(a, &e),
            }
        }
        for (w, n) in self.ports.work_wake.iter().enumerate() {
            if woken[w]
                && let Err(e) = n.notify()
            {
                tracing::warn!(island = self.id, worker = w, "cannot wake worker: {e:?}");
            }
        }
        Ok(())
    }

    fn undelivered(&mut self, a: Assignment, why: &str) {
        tracing::warn!(
            island = self.id,
            worker = a.worker,
            "plan not delivered ({why}): waiting for a ready worker"
        );
        let now = self.now();
        self.dispatch.undelivered(a, now);
        self.log(serde_json::json!({"event": "worker", "island": self.id, "worker": a.worker, "status": "undelivered", "detail": why}));
    }

    fn emigrate(&mut self, g: u64) -> Result<(), IslandError> {
        let migrants: Vec<Member> = self.island.emigrants(self.spec.search.migration.count);
        let of = u16::try_from(migrants.len()).unwrap_or(u16::MAX);
        let run = self.run_id();
        let destinations: Vec<u32> = self.ports.outbox.keys().copied().collect();
        for to in destinations {
            for (rank, m) in migrants.iter().enumerate() {
                let genes: Vec<u16> = m.plan.iter().map(|x| x.get()).collect();
                let mut header =
                    PlanHeader::new(MessageKind::Migrant, run, self.id, g, 0.0, 0, &genes);
                header.set_evaluation(&m.eval);
                header.to = to;
                header.rank = rank as u16;
                header.of = of;
                self.outgoing.push_back((header, genes));
            }
        }
        self.send_outgoing();
        Ok(())
    }

    /// Sends the migrants not yet delivered. One that finds no subscriber (its island is still
    /// starting) or a full buffer (its island is far behind) waits here and goes again at the
    /// next wake-up; only a destination reported lost makes it undelivered.
    fn send_outgoing(&mut self) {
        let mut woken: Vec<u32> = Vec::new();
        let mut records = Vec::new();
        for _ in 0..self.outgoing.len() {
            let Some((header, genes)) = self.outgoing.pop_front() else {
                break;
            };
            let to = header.to;
            let Some((publisher, _)) = self.ports.outbox.get(&to) else {
                // Its island was reported lost.
                records.push((header, genes.len(), 0));
                continue;
            };
            match ipc::send_plan(publisher, header, &genes) {
                Ok(n) if n > 0 => {
                    records.push((header, genes.len(), unix_micros()));
                    if !woken.contains(&to) {
                        woken.push(to);
                    }
                }
                other => {
                    if !self.waiting_logged {
                        tracing::info!(
                            island = self.id,
                            to,
                            generation = header.generation,
                            "migrant waits for its island to take it: {other:?}"
                        );
                        self.waiting_logged = true;
                    }
                    self.outgoing.push_back((header, genes));
                }
            }
        }
        for to in woken {
            if let Some((_, wake)) = self.ports.outbox.get(&to)
                && let Err(e) = wake.notify()
            {
                tracing::warn!(island = self.id, to, "cannot wake island: {e:?}");
            }
        }
        for (h, len, t_us) in records {
            let ok = t_us > 0;
            if ok {
                self.counters.sent += 1;
            } else {
                self.counters.undelivered += 1;
            }
            self.log(serde_json::json!({
                "event": if ok { "sent" } else { "undelivered" }, "from": self.id, "to": h.to,
                "generation": h.generation, "rank": h.rank, "of": h.of, "plan_hash": h.plan_hash,
                "fitness": h.fitness, "len": len, "t_us": t_us,
            }));
        }
    }

    fn immigrate(&mut self, g: u64, migrants: Vec<(u32, Member)>) {
        for (rank_in_order, (from, m)) in migrants.into_iter().enumerate() {
            let genes: Vec<u16> = m.plan.iter().map(|x| x.get()).collect();
            let fitness = m.eval.fitness;
            let worst = self.island.worst_fitness();
            let quarantined = self.island.in_restart_quarantine();
            let accepted = self.island.immigrate(m);
            if accepted {
                self.counters.accepted += 1;
            }
            let reason = match (accepted, quarantined) {
                (true, _) => None,
                (false, true) => Some("restart_quarantine"),
                (false, false) => Some("not_better"),
            };
            self.log(serde_json::json!({
                "event": "received", "from": from, "to": self.id, "generation": g,
                "order": rank_in_order, "plan_hash": selfplan_proto::plan_hash(&genes),
                "fitness": fitness, "len": genes.len(), "accepted": accepted,
                "worst_before": worst, "reason": reason,
            }));
        }
    }

    fn after_generation(&mut self, g: u64) -> Result<(), IslandError> {
        self.report_best(g);
        self.report(ReportKind::Progress, g);
        let best = self
            .island
            .best()
            .map_or(f64::NEG_INFINITY, |b| b.eval.fitness);
        let reached = self.island.best().is_some_and(|b| b.eval.reached);
        self.log(serde_json::json!({
            "event": "progress", "island": self.id, "generation": g,
            "evaluations": self.island.evaluations(), "best_fitness": best, "reached": reached,
        }));
        if let Some(log) = &mut self.log
            && let Err(e) = log.flush()
        {
            tracing::error!(island = self.id, "cannot write the island log: {e}");
            self.log = None;
        }
        let max_gen = self.spec.search.stop.max_generations;
        if self.stop_now || self.stop_at.is_some_and(|s| g >= s) || max_gen.is_some_and(|m| g >= m)
        {
            self.finish()?;
            return Ok(());
        }
        if self
            .spec
            .checkpoint_every
            .is_some_and(|k| k > 0 && g.is_multiple_of(k))
        {
            self.save(g);
        }
        let members: std::collections::HashSet<u64> = self
            .island
            .members()
            .iter()
            .map(|m| plan_hash_ids(&m.plan))
            .collect();
        self.simulated_by.retain(|h, _| members.contains(h));
        self.island.breed();
        self.batch = self.island.batch();
        self.dispatch.start(g, &self.batch);
        let prefer: Vec<Option<u32>> = self
            .island
            .batch_heads()
            .into_iter()
            .map(|h| h.and_then(|p| self.simulated_by.get(&plan_hash_ids(p)).copied()))
            .collect();
        self.dispatch.prefer(&prefer);
        self.phase = Phase::Evaluating;
        Ok(())
    }

    /// Writes the island's state after generation `g` (before it breeds) for the coordinator's
    /// checkpoint, beside and renamed into place, and says so. A failure is logged: the
    /// coordinator keeps its previous checkpoint and the search goes on.
    fn save(&mut self, g: u64) {
        let Some(dir) = self.spec.state_dir.clone() else {
            return;
        };
        let path = crate::spec::saved_state_file(&dir, self.id, g);
        let tmp = path.with_extension("tmp");
        let written = postcard::to_stdvec(&self.island)
            .map_err(|e| e.to_string())
            .and_then(|bytes| {
                std::fs::write(&tmp, bytes)
                    .and_then(|()| std::fs::rename(&tmp, &path))
                    .map_err(|e| e.to_string())
            });
        match written {
            Ok(()) => self.report(ReportKind::Saved, g),
            Err(e) => tracing::error!(
                island = self.id,
                generation = g,
                "state not saved for the checkpoint ({}): {e}",
                path.display()
            ),
        }
    }

    fn finish(&mut self) -> Result<(), IslandError> {
        let g = self.island.generation();
        self.report(ReportKind::Finished, g);
        self.phase = Phase::Finished;
        Ok(())
    }

    fn report_best(&mut self, g: u64) {
        let Some(best) = self.island.best() else {
            return;
        };
        let key = (best.eval.fitness.to_bits(), plan_hash_ids(&best.plan));
        if self.last_best == Some(key) {
            return;
        }
        // Length and hash are set by the send.
        let mut header = PlanHeader::new(MessageKind::Best, self.run_id(), self.id, g, 0.0, 0, &[]);
        header.set_evaluation(&best.eval);
        header.evaluations = self.island.evaluations();
        match ipc::send_plan_ids(&self.ports.best, header, &best.plan) {
            Ok(n) if n > 0 => {
                self.last_best = Some(key);
                self.news = true;
            }
            other => {
                self.counters.undelivered += 1;
                tracing::error!(
                    island = self.id,
                    generation = g,
                    "best plan not delivered to the coordinator: {other:?}"
                );
            }
        }
    }

    fn report(&mut self, kind: ReportKind, g: u64) {
        let best = self.island.best();
        let r = Report {
            version: PROTOCOL_VERSION,
            kind: kind as u16,
            from: self.id,
            run: self.run_id(),
            generation: g,
            evaluations: self.island.evaluations(),
            simulations: self.island.simulations(),
            modules: self.modules,
            best_fitness: best.map_or(f64::NEG_INFINITY, |b| b.eval.fitness),
            reached: u8::from(best.is_some_and(|b| b.eval.reached)),
            stall: self.island.stall(),
            migrants_sent: self.counters.sent,
            migrants_accepted: self.counters.accepted,
            migrants_refused: self.counters.refused,
            undelivered: self.counters.undelivered,
            late_results: self.dispatch.late(),
            retried: self.dispatch.retried(),
            quarantined: self.dispatch.quarantined(),
            restarts: self.island.restarts(),
            reserved: [0; 7],
            applied: self.applied,
            resumed: self.resumed,
            store_bytes: 0,
        };
        self.reported = Instant::now();
        match ipc::send_fixed(&self.ports.report, r) {
            Ok(n) if n > 0 => {}
            other => {
                self.counters.undelivered += 1;
                tracing::error!(
                    island = self.id,
                    generation = g,
                    "report not delivered to the coordinator: {other:?}"
                );
            }
        }
        // The goal reached comes with a better plan, so with news.
        let due = self
            .woke_coordinator
            .is_none_or(|t| t.elapsed() >= PROGRESS_WAKE_EVERY);
        if kind != ReportKind::Progress || self.news || due {
            self.woke_coordinator = Some(Instant::now());
            self.news = false;
            if let Err(e) = self.ports.coordinator.notify() {
                tracing::warn!(island = self.id, "cannot wake the coordinator: {e:?}");
            }
        }
    }
}
