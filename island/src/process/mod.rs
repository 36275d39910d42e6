//! The island process (feature `process`): one [`IslandNode`] wired to iceoryx2. The node holds
//! the island and decides; this file is its ports and a loop: what arrives (control, results,
//! migrants) goes into the node as events, with a tick after each round, and the node's actions
//! go out (plans to the sim-workers, migrants to the neighbours, reports and best plans to the
//! coordinator, saved states into the run directory, lines into the JSON-lines log). Started by
//! `selfplan plan`, not by hand: the coordinator runs its own executable under the name
//! [`ISLAND_NAME`], and the `selfplan-island` binary is this code on its own. Exit codes: those
//! of [`selfplan_child`].

mod error;
mod log;
mod ports;
mod state;

pub use error::IslandError;
use ports::Ports;

use crate::node::{Action, Event, IslandNode, Note};
use crate::{Island, IslandSpec};
use selfplan_child as child;
use selfplan_proto::services::{self as ipc, IpcError};
use selfplan_proto::wire::{ControlKind, Report, ReportKind};
use serde_json::json;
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
/// coordinator at most this often; every other report wakes it at once. (A wake-up a
/// generation per island cost the coordinator about 80 us each, and a core on a small machine.)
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

/// The transport's side of an island: ports, what waits to be sent, its own counters.
struct Proc {
    node: IslandNode,
    ports: Ports,
    id: u32,
    run: u64,
    epoch: Instant,
    log: log::LogFile,
    state_dir: Option<std::path::PathBuf>,
    sent: u64,
    undelivered: u64,
    /// Simulates received migrants again (through its own store: a sender's migrants share
    /// prefixes).
    sim: selfplan_sim::Simulator,
    verifier: selfplan_sim::Evaluator,
    reported: Instant,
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
    let (ports, listener) = Ports::open(&spec, id)?;
    let saved = if spec.resume {
        Some(state::load(&spec, id)?)
    } else {
        None
    };
    let log = log::LogFile::open(&spec, id)?;
    let parent = spec.parent;
    let mut p = Proc {
        id,
        run: layout.run_id,
        state_dir: spec.state_dir.clone(),
        node: IslandNode::new(spec, id, saved)?,
        ports,
        epoch: Instant::now(),
        log,
        sent: 0,
        undelivered: 0,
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
    let first = p.node.start();
    p.act(first);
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
        if p.drain_control()? {
            break;
        }
        if !workers_up {
            workers_up = p.ports.work.iter().all(|(s, _, _)| s.subscribers() > 0);
            if !workers_up {
                // Woken when the last worker is ready; meanwhile looking less and less often,
                // so that many islands do not take the cores from the workers starting.
                ipc::wait_for_wake(&listener, look_again)?;
                look_again = (look_again * 2).min(START_TICK_MAX);
                continue;
            }
        }
        p.drain_results()?;
        p.drain_inbox()?;
        if !p.ports.outgoing.is_empty() {
            p.send_outgoing();
        }
        let now = p.epoch.elapsed();
        let actions = p.node.on(Event::Tick { now })?;
        p.act(actions);
        if p.reported.elapsed() >= ALIVE_EVERY {
            let g = p.node.island().generation();
            p.report(p.node.report(ReportKind::IslandAlive, g));
        }
        ipc::wait_for_wake(&listener, TICK)?;
    }
    p.log.close()?;
    Ok(())
}

impl Proc {
    /// Whether the coordinator said to exit; every other order goes to the node.
    fn drain_control(&mut self) -> Result<bool, IslandError> {
        while let Some(sample) = self
            .ports
            .control
            .receive()
            .map_err(IpcError::port("control"))?
        {
            let c = *sample.payload();
            drop(sample);
            let Some(kind) = c.kind_for(self.run) else {
                tracing::warn!(island = self.id, "ignored a control message of another run");
                continue;
            };
            if kind == ControlKind::Shutdown {
                return Ok(true);
            }
            if kind == ControlKind::WorkerLost {
                // What the worker answered before it died is in the results queue: take it
                // first, so only plans it never answered go back.
                self.drain_results()?;
            }
            let (target, value) = (c.target, c.value);
            let actions = self.node.on(Event::Control {
                kind,
                target,
                value,
            })?;
            self.act(actions);
        }
        Ok(false)
    }

    fn drain_results(&mut self) -> Result<(), IslandError> {
        while let Some(sample) = self
            .ports
            .results
            .receive()
            .map_err(IpcError::port("results"))?
        {
            let r = *sample.payload();
            drop(sample);
            if !selfplan_proto::wire::result_is_for(&r, self.run) || r.island != self.id {
                tracing::warn!(
                    island = self.id,
                    "ignored a result of another run or island"
                );
                continue;
            }
            let event = Event::Result {
                generation: r.generation,
                index: r.index,
                attempt: r.attempt,
                worker: r.worker,
                eval: r.evaluation(),
                applied: r.applied,
                resumed: r.resumed_at > 0,
            };
            self.node.on(event)?;
        }
        Ok(())
    }

    fn drain_inbox(&mut self) -> Result<(), IslandError> {
        while let Some(sample) = self
            .ports
            .inbox
            .receive()
            .map_err(IpcError::port("inbox"))?
        {
            let header = *sample.user_header();
            let genes: Vec<u16> = sample.payload().to_vec();
            drop(sample);
            let (sim, verifier) = (&self.sim, &self.verifier);
            let simulate =
                &mut |plan: &[selfplan_proto::ModuleId]| verifier.evaluate(sim, plan).0.evaluation;
            let event = Event::Migrant {
                header: &header,
                genes: &genes,
                simulate,
            };
            let actions = self.node.on(event)?;
            self.act(actions);
        }
        Ok(())
    }

    /// Carries out the node's actions, in order.
    fn act(&mut self, actions: Vec<Action>) {
        let mut woken = vec![false; self.ports.work.len()];
        let mut migrants = false;
        for action in actions {
            match action {
                Action::Evaluate {
                    generation,
                    assignment: a,
                } => {
                    let Some(plan) = self.node.batch_plan(generation, a.index) else {
                        continue;
                    };
                    let header = self.node.work_header(generation, &a);
                    let why = match self.ports.send_work(a.worker, header, plan) {
                        Ok(()) => {
                            woken[a.worker as usize] = true;
                            continue;
                        }
                        Err(why) => why,
                    };
                    tracing::warn!(
                        island = self.id,
                        worker = a.worker,
                        "plan not delivered ({why})"
                    );
                    let event = Event::Undelivered { assignment: a, why };
                    if let Ok(more) = self.node.on(event) {
                        self.act(more);
                    }
                }
                Action::Migrate { header, genes } => {
                    self.ports.outgoing.push_back((header, genes));
                    migrants = true;
                }
                Action::Report(r) => {
                    // A report counts the migrants sent before it.
                    if std::mem::take(&mut migrants) {
                        self.send_outgoing();
                    }
                    self.report(r);
                }
                Action::Best { header, plan } => {
                    match ipc::send_plan_ids(&self.ports.best, header, &plan) {
                        Ok(n) if n > 0 => self.news = true,
                        other => {
                            self.undelivered += 1;
                            self.node.best_undelivered();
                            tracing::error!(island = self.id, "best plan not delivered: {other:?}");
                        }
                    }
                }
                Action::Save { generation, island } => self.save(generation, &island),
                Action::Note(note) => self.note(note),
            }
        }
        for (w, (_, _, wake)) in self.ports.work.iter().enumerate() {
            if woken[w]
                && let Err(e) = wake.notify()
            {
                tracing::warn!(island = self.id, worker = w, "cannot wake worker: {e:?}");
            }
        }
        if migrants {
            self.send_outgoing();
        }
    }

    /// Sends the migrants waiting; each one sent or given up (its island lost) is counted
    /// and logged.
    fn send_outgoing(&mut self) {
        let destinations = self.node.destinations().clone();
        for (h, len, t_us) in self.ports.send_migrants(self.id, &destinations) {
            if t_us > 0 {
                self.sent += 1;
            } else {
                self.undelivered += 1;
            }
            self.log.write(json!({
                "event": if t_us > 0 { "sent" } else { "undelivered" }, "from": self.id,
                "to": h.to, "generation": h.generation, "rank": h.rank, "of": h.of,
                "plan_hash": h.plan_hash, "fitness": h.fitness, "len": len, "t_us": t_us,
            }));
        }
    }

    fn note(&mut self, note: Note) {
        log::trace(self.id, &note);
        let flush = matches!(note, Note::Progress { .. });
        if self.log.is_on() {
            self.log.write(log::line(self.id, note));
            if flush {
                self.log.flush();
            }
        }
    }

    /// Writes the island's state after generation `g` for the coordinator's checkpoint and
    /// says so; a failure is logged (the coordinator keeps its previous checkpoint).
    fn save(&mut self, g: u64, island: &Island) {
        let Some(dir) = self.state_dir.clone() else {
            return;
        };
        match state::save(&dir, self.id, g, island) {
            Ok(()) => self.report(self.node.report(ReportKind::Saved, g)),
            Err(e) => tracing::error!(island = self.id, generation = g, "state not saved: {e}"),
        }
    }

    /// Sends a report with this process's counters, and wakes the coordinator for it when it
    /// says something new or [`PROGRESS_WAKE_EVERY`] has passed.
    fn report(&mut self, mut r: Report) {
        r.migrants_sent = self.sent;
        r.undelivered += self.undelivered;
        self.reported = Instant::now();
        if !matches!(ipc::send_fixed(&self.ports.report, r), Ok(n) if n > 0) {
            self.undelivered += 1;
            tracing::error!(
                island = self.id,
                generation = r.generation,
                "report not delivered"
            );
        }
        let due = self
            .woke_coordinator
            .is_none_or(|t| t.elapsed() >= PROGRESS_WAKE_EVERY);
        if r.kind != ReportKind::Progress as u16 || self.news || due {
            self.woke_coordinator = Some(Instant::now());
            self.news = false;
            if let Err(e) = self.ports.coordinator.notify() {
                tracing::warn!(island = self.id, "cannot wake the coordinator: {e:?}");
            }
        }
    }
}
