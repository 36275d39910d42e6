//! Supervision as pure state machines: what the coordinator's run loop and an agent decide, as
//! functions of (state, event) -> orders. The processes feed them what they see (a report, a
//! best plan, a process exit, a host lost or back, a tick with the time elapsed) and carry out
//! the orders they return (stop at a generation, stop now, restart a worker, give up a host,
//! shut down, a log line). No clock, no I/O: time arrives in the events, so every sequence of
//! events can be replayed in a unit test.

use crate::planfile::{Faults, NetFaults};
use crate::runfile::HostMap;
use crate::search::Outcome;
use crate::tracker::{Reported, RunTracker};
use selfplan_island::{Member, StopReason, StopRules};
use selfplan_proto::wire::envelope::Body;
use selfplan_proto::wire::{Control, ControlKind, Report, ReportKind};
use selfplan_proto::{MessageKind, PlanHeader, PlanRules, check_plan};
use std::collections::BTreeSet;

/// Worker restarts over a run (per host) before a dead slot stays dead.
pub const MAX_RESTARTS: u32 = 200;
/// Seconds islands get to finish once the run is stopped.
pub const STOP_TIMEOUT_S: f64 = 30.0;
/// Seconds a started worker gets to report ready before it is taken for hung.
pub const WORKER_START_S: f64 = 60.0;
/// A worker that dies within this many seconds of its start died quickly: its next restart
/// waits (0.1 s, doubled for every further quick death, at most [`MAX_BACKOFF_S`]).
pub const QUICK_DEATH_S: f64 = 3.0;
pub const MAX_BACKOFF_S: f64 = 10.0;
/// Seconds between the notes that the run waits for a silent island.
pub const SILENT_NOTE_S: f64 = 10.0;

/// How a child process ended, as the operator should read it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ExitHow {
    pub code: Option<i32>,
    pub signal: Option<i32>,
}

impl ExitHow {
    /// It refused its input (exit 2): starting it again would fail again.
    pub fn bad_input(&self) -> bool {
        self.code == Some(i32::from(selfplan_proto::Exit::BadInput.code()))
    }
}

impl std::fmt::Display for ExitHow {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match (self.code, self.signal) {
            (Some(2), _) => write!(f, "exit code 2: bad input, see its error above"),
            (Some(c), _) => write!(f, "exit code {c}"),
            (_, Some(7)) => write!(
                f,
                "signal 7, SIGBUS: out of shared memory (is /dev/shm full?)"
            ),
            (_, Some(9)) => write!(f, "signal 9, SIGKILL"),
            (_, Some(6)) => write!(f, "signal 6, SIGABRT"),
            (_, Some(11)) => write!(f, "signal 11, SIGSEGV"),
            (_, Some(s)) => write!(f, "signal {s}"),
            (None, None) => write!(f, "unknown status"),
        }
    }
}

/// One host's sim-worker slots: which run, which are hung (silent past the deadline), which
/// wait for a restart (with back-off) or for their first report, which stay down.
#[derive(Debug, Clone)]
pub struct WorkerWatch {
    max_restarts: u32,
    restarts: u32,
    /// Seconds of silence after which a running worker is hung.
    deadline: f64,
    slots: Vec<Slot>,
    /// Whether a tick has come (the first dates every slot: time before it was start-up).
    ticked: bool,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum SlotState {
    /// Started (or restarted) at this time, not ready yet.
    Starting(f64),
    /// Ready; last heard of at this time.
    Running(f64),
    /// Told to die (hung); waiting for its exit.
    Killing,
    /// Dead; restarted at this time.
    Waiting(f64),
    /// Dead for good (bad input, or no restarts left).
    Down,
}

#[derive(Debug, Clone, Copy)]
struct Slot {
    state: SlotState,
    /// When it was last started.
    started: f64,
    /// Deaths soon after a start, in a row.
    quick_deaths: u32,
    /// Restarted and not yet announced ready (the islands were told it is lost).
    restarted: bool,
    /// It said it is alive (or ready) since the last tick: the tick dates it.
    heard: bool,
}

impl WorkerWatch {
    /// `workers` slots, all running (ready) at time 0; one silent `deadline` seconds is hung.
    pub fn new(workers: u32, max_restarts: u32, deadline: f64) -> WorkerWatch {
        WorkerWatch {
            max_restarts,
            restarts: 0,
            deadline,
            slots: vec![
                Slot {
                    state: SlotState::Running(0.0),
                    started: 0.0,
                    quick_deaths: 0,
                    restarted: false,
                    heard: false,
                };
                workers as usize
            ],
            ticked: false,
        }
    }

    /// Worker `w` ended at `now`: its plans go to the others ([`Order::WorkerLost`]); it is
    /// restarted while restarts last, at once or after a back-off if it died soon after its
    /// start, and never when it refused its input. Returns the orders and what to log.
    fn exited(&mut self, w: u32, how: ExitHow, now: f64) -> (Vec<Order>, String) {
        let can_restart = self.restarts < self.max_restarts;
        let Some(slot) = self.slots.get_mut(w as usize) else {
            return (
                vec![Order::WorkerLost(w, false)],
                format!("an unknown sim-worker {w} ended ({how})"),
            );
        };
        // The plan it was on is to blame if it died of itself (a crash, an exit) or hung (we
        // killed it); not if someone else killed it (an operator, the OOM killer): then its
        // plans are innocent and go again without a strike.
        let killed_by_others = how.signal == Some(9) && slot.state != SlotState::Killing;
        let mut orders = vec![Order::WorkerLost(w, !killed_by_others)];
        if how.bad_input() {
            slot.state = SlotState::Down;
            return (
                orders,
                format!("sim-worker {w} ended ({how}); it is not restarted"),
            );
        }
        if !can_restart {
            slot.state = SlotState::Down;
            return (
                orders,
                format!(
                    "sim-worker {w} ended ({how}); {} restarts used, it stays down",
                    self.max_restarts
                ),
            );
        }
        self.restarts += 1;
        slot.restarted = true;
        if now - slot.started < QUICK_DEATH_S {
            slot.quick_deaths += 1;
        } else {
            slot.quick_deaths = 0;
        }
        let wait = if slot.quick_deaths <= 1 {
            0.0
        } else {
            (0.1 * 2f64.powi(i32::try_from(slot.quick_deaths - 2).unwrap_or(30))).min(MAX_BACKOFF_S)
        };
        let msg = if wait > 0.0 {
            slot.state = SlotState::Waiting(now + wait);
            format!(
                "sim-worker {w} ended ({how}) {} times soon after starting; its plans go to the others; restarting it in {wait:.1} s",
                slot.quick_deaths
            )
        } else {
            slot.state = SlotState::Starting(now);
            slot.started = now;
            orders.push(Order::RestartWorker(w));
            format!("sim-worker {w} ended ({how}); its plans go to the others; restarting it")
        };
        (orders, msg)
    }

    /// Worker `w` reported ready: true if it was restarted (the islands may use it again).
    fn ready(&mut self, w: u32, now: f64) -> bool {
        let Some(slot) = self.slots.get_mut(w as usize) else {
            return false;
        };
        if matches!(slot.state, SlotState::Starting(_)) {
            slot.state = SlotState::Running(now);
        }
        slot.heard = true;
        std::mem::take(&mut slot.restarted)
    }

    /// Worker `w` said it is alive; the next tick dates it (events between ticks carry the
    /// previous tick's time).
    fn alive(&mut self, w: u32) {
        if let Some(slot) = self.slots.get_mut(w as usize) {
            slot.heard = true;
        }
    }

    /// Restarts whose back-off is over, and workers silent past the deadline (killed; their
    /// exit restarts them).
    fn tick(&mut self, now: f64) -> Vec<Order> {
        let mut orders = Vec::new();
        let first = !std::mem::replace(&mut self.ticked, true);
        for (w, slot) in self.slots.iter_mut().enumerate() {
            let w = u32::try_from(w).unwrap_or(u32::MAX);
            if let SlotState::Running(t) = &mut slot.state
                && (first || std::mem::take(&mut slot.heard))
            {
                *t = now;
            }
            match slot.state {
                SlotState::Waiting(at) if now >= at => {
                    slot.state = SlotState::Starting(now);
                    slot.started = now;
                    orders.push(Order::RestartWorker(w));
                }
                SlotState::Running(seen) if now - seen > self.deadline => {
                    slot.state = SlotState::Killing;
                    orders.push(Order::KillWorker(w));
                    orders.push(Order::Log(format!(
                        "sim-worker {w} silent for {:.1} s (hung or stopped): killing it; it is restarted",
                        now - seen
                    )));
                }
                SlotState::Starting(at) if now - at > WORKER_START_S.max(self.deadline) => {
                    slot.state = SlotState::Killing;
                    orders.push(Order::KillWorker(w));
                    orders.push(Order::Log(format!(
                        "sim-worker {w} not ready {:.0} s after its start: killing it",
                        now - at
                    )));
                }
                _ => {}
            }
        }
        orders
    }

    pub fn restarts(&self) -> u32 {
        self.restarts
    }

    /// Slots not running: restarted and not ready yet, waiting, or down.
    pub fn down(&self) -> u32 {
        let n = self
            .slots
            .iter()
            .filter(|s| s.restarted || matches!(s.state, SlotState::Down | SlotState::Killing))
            .count();
        u32::try_from(n).unwrap_or(u32::MAX)
    }

    /// Whether no worker runs and none will be restarted.
    fn exhausted(&self) -> bool {
        self.slots.iter().all(|s| s.state == SlotState::Down)
    }
}

/// What a supervisor orders; the loop that feeds it carries them out in order.
#[derive(Debug, Clone, PartialEq)]
pub enum Order {
    /// Every island: evolve up to this generation, then finish (deterministic stop).
    StopAt(u64),
    /// Every island: finish now.
    StopNow,
    /// Every island: island `i` is gone, do not wait for its migrants.
    IslandLost(u32),
    /// This host's islands: worker slot `w` died, resend what it held; `true` if the plan it
    /// was on is to blame (a lost attempt towards quarantine).
    WorkerLost(u32, bool),
    /// This host's islands: worker slot `w` is ready again.
    WorkerUp(u32),
    /// Start worker slot `w` again.
    RestartWorker(u32),
    /// Kill worker slot `w` (hung); its exit restarts it.
    KillWorker(u32),
    /// Kill island `i` (silent past `--island-deadline`, given up as lost).
    KillIsland(u32),
    /// Host `h` is given up (its islands are lost).
    GiveUpHost(u32),
    /// Tell the coordinator about this host's workers (agents).
    Health {
        workers_restarted: u32,
        workers_down: u32,
        note: String,
    },
    /// Tell the coordinator an island of this host ended (agents).
    Exited {
        island: u32,
        clean: bool,
        how: String,
    },
    /// Stop every process and leave the loop, for this reason.
    ShutDown(String),
    /// A line for the operator.
    Log(String),
}

impl Order {
    /// The control message this order sends to the run's processes, if it is one.
    pub fn control(&self, run: u64) -> Option<Control> {
        let (kind, target, value) = match *self {
            Order::StopAt(g) => (ControlKind::StopAt, 0, g),
            Order::StopNow => (ControlKind::StopNow, 0, 0),
            Order::IslandLost(i) => (ControlKind::IslandLost, i, 0),
            Order::WorkerLost(w, blame) => (ControlKind::WorkerLost, w, u64::from(blame)),
            Order::WorkerUp(w) => (ControlKind::WorkerUp, w, 0),
            _ => return None,
        };
        Some(Control::new(run, kind, target, value))
    }
}

/// What the coordinator's run loop sees.
#[derive(Debug, Clone)]
pub enum RunEvent {
    /// A report of an island or worker, of this run (others are dropped before), by kind.
    Report(ReportKind, Report),
    /// An island's improved best plan as of `generation`.
    Best {
        island: u32,
        generation: u64,
        member: Member,
    },
    /// A process of this host ended (island or worker).
    IslandExited {
        island: u32,
        how: ExitHow,
    },
    WorkerExited {
        worker: u32,
        how: ExitHow,
    },
    /// An island of host `host` ended, as its agent says.
    RemoteIslandExited {
        host: u32,
        island: u32,
        clean: bool,
        how: String,
    },
    /// Host `host`'s agent about its workers.
    RemoteHealth {
        host: u32,
        workers_restarted: u32,
        workers_down: u32,
        note: String,
    },
    /// Host `host`'s liveliness went, or came back.
    HostDown(u32),
    HostUp(u32),
    /// Time passed (seconds since the run started); whether SIGINT/SIGTERM arrived.
    Tick {
        elapsed: f64,
        interrupted: bool,
    },
}

/// The other hosts of a run, as the coordinator's supervisor needs them.
#[derive(Debug, Clone)]
pub struct Hosts {
    pub names: Vec<String>,
    /// The islands of each host.
    pub islands: Vec<Vec<u32>>,
    /// The coordinator's host.
    pub coordinator: u32,
    /// Seconds a host may stay unreachable before it is given up.
    pub grace_s: f64,
}

/// How long processes may stay silent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Deadlines {
    /// Seconds a ready sim-worker may stay silent before it is hung (killed and restarted).
    pub worker: f64,
    /// Seconds an island may stay silent before it is given up as lost; `None`: waited for,
    /// and the wait reported every [`SILENT_NOTE_S`].
    pub island: Option<f64>,
}

impl Default for Deadlines {
    fn default() -> Self {
        Deadlines {
            worker: 10.0,
            island: None,
        }
    }
}

/// The coordinator's decisions over a run: reports into the [`RunTracker`], exits of islands,
/// workers and hosts, silent processes, and when the run stops.
#[derive(Debug)]
pub struct RunSupervisor {
    tracker: RunTracker,
    islands: u32,
    deterministic: bool,
    wall_seconds: Option<f64>,
    /// Whether this host runs islands (a coordinator without workers' islands never stalls on
    /// them).
    local_islands: bool,
    hosts: Option<Hosts>,
    latest: Vec<Option<Report>>,
    /// The most bytes a worker said its state store held.
    store_bytes_max: u64,
    /// Per worker slot: plans simulated as of its last two heartbeats.
    worker_plans: Vec<(u64, u64)>,
    stop: Option<(Option<u64>, StopReason)>,
    stopped_at: Option<f64>,
    /// Whether each island's process is (as far as we know) running.
    running: Vec<bool>,
    /// When each island was last heard of (dated by the tick after; `None` before the first
    /// tick), whether since the last tick, whether ever, and whether it said it finished.
    island_seen: Vec<Option<f64>>,
    island_heard: Vec<bool>,
    heard_once: Vec<bool>,
    finished: Vec<bool>,
    /// When the run last said it waits for each silent island.
    silent_noted: Vec<f64>,
    island_deadline: Option<f64>,
    /// Hosts whose liveliness went, and since when.
    unreachable: Vec<Option<f64>>,
    /// Worker restarts on each other host, as its agent last said.
    remote_restarts: Vec<u32>,
    workers: WorkerWatch,
    faults: Faults,
    /// Seconds since the start, as of the latest tick.
    now: f64,
    done: bool,
}

impl RunSupervisor {
    /// A run of `islands` islands (`local_islands` of them on this host) with this host's
    /// `workers`, stopping by `rules` (and `wall_seconds`), across `hosts` if given, with the
    /// `deadlines` of silent processes.
    pub fn new(
        islands: u32,
        local_islands: bool,
        workers: u32,
        rules: StopRules,
        deterministic: bool,
        hosts: Option<Hosts>,
        deadlines: Deadlines,
    ) -> RunSupervisor {
        let n_hosts = hosts.as_ref().map_or(0, |h| h.names.len());
        RunSupervisor {
            tracker: RunTracker::new(islands, rules, deterministic),
            islands,
            deterministic,
            wall_seconds: rules.max_wall_seconds,
            local_islands,
            hosts,
            latest: vec![None; islands as usize],
            store_bytes_max: 0,
            worker_plans: vec![(0, 0); workers as usize],
            stop: None,
            stopped_at: None,
            running: vec![true; islands as usize],
            island_seen: vec![None; islands as usize],
            island_heard: vec![false; islands as usize],
            heard_once: vec![false; islands as usize],
            finished: vec![false; islands as usize],
            silent_noted: vec![0.0; islands as usize],
            island_deadline: deadlines.island,
            unreachable: vec![None; n_hosts],
            remote_restarts: vec![0; n_hosts],
            workers: WorkerWatch::new(workers, MAX_RESTARTS, deadlines.worker),
            faults: Faults::default(),
            now: 0.0,
            done: false,
        }
    }

    /// Each island's latest report (for the live view).
    pub fn latest(&self) -> &[Option<Report>] {
        &self.latest
    }

    /// A run resumed from the checkpoint of generation `g` with these islands (see
    /// [`RunTracker::resume_from`]).
    pub fn resume_from(
        &mut self,
        g: u64,
        islands: &[selfplan_island::Island],
        history: Vec<f64>,
        first_success: Option<(u64, u64)>,
    ) {
        let states = islands
            .iter()
            .map(|i| {
                let best = i.best().cloned();
                let r = Reported {
                    generation: g,
                    evaluations: i.evaluations(),
                    simulations: i.simulations(),
                    modules: i.modules(),
                    best_fitness: best.as_ref().map_or(f64::NEG_INFINITY, |b| b.eval.fitness),
                    reached: best.as_ref().is_some_and(|b| b.eval.reached),
                    stall: i.stall(),
                };
                (r, best)
            })
            .collect();
        self.tracker.resume_from(g, states, history, first_success);
    }

    /// What the coordinator knows as of the generation every live island has completed: its
    /// number, the evaluations then, the best plan then, and whether the stop is decided.
    pub fn summary(&mut self) -> crate::progress::Summary {
        let decided =
            self.stop.is_some() || (self.deterministic && self.tracker.stop_generation().is_some());
        let g = (0..self.islands)
            .filter(|&i| !self.tracker.is_lost(i))
            .map(|i| self.tracker.latest(i).map_or(0, |r| r.generation))
            .min()
            .unwrap_or(0);
        let (evaluations, _) = self.tracker.totals_at(Some(g));
        crate::progress::Summary {
            generation: g,
            evaluations,
            best: self
                .tracker
                .best_at(Some(g))
                .map(|(i, m)| crate::progress::Best::of(i, m)),
            decided,
            workers_busy: Some(
                self.worker_plans
                    .iter()
                    .filter(|(before, now)| now > before)
                    .count() as u32,
            ),
        }
    }

    /// Whether the run is known to stop at or before generation `g` (no checkpoint of `g` is
    /// then needed).
    pub fn stops_by(&mut self, g: u64) -> bool {
        if let Some((at, _)) = self.stop {
            return at.is_none_or(|a| a <= g);
        }
        self.deterministic && self.tracker.stop_generation().is_some_and(|(s, _)| s <= g)
    }

    /// The best fitness after each generation up to `g`, and the first success.
    pub fn history(&self, g: u64) -> (Vec<f64>, Option<(u64, u64)>) {
        (self.tracker.best_history(g), self.tracker.first_success())
    }

    /// Whether a [`Order::ShutDown`] was given.
    pub fn is_done(&self) -> bool {
        self.done
    }

    fn host_name(&self, h: u32) -> String {
        self.hosts
            .as_ref()
            .and_then(|x| x.names.get(h as usize))
            .cloned()
            .unwrap_or_else(|| format!("#{h}"))
    }

    /// Takes one event; returns what to do.
    pub fn on(&mut self, event: RunEvent) -> Vec<Order> {
        let mut orders = Vec::new();
        match event {
            RunEvent::Report(kind, r) => self.report(kind, r, &mut orders),
            RunEvent::Best {
                island,
                generation,
                member,
            } => {
                self.heard(island);
                if let Err(e) = self.tracker.best(island, generation, member) {
                    orders.push(Order::Log(format!("bad best-plan report: {e}")));
                }
            }
            RunEvent::IslandExited { island, how } => {
                let clean = self
                    .latest
                    .get(island as usize)
                    .copied()
                    .flatten()
                    .is_some_and(|r| r.kind == ReportKind::Finished as u16);
                self.island_ended(island, &how.to_string(), clean, &mut orders);
            }
            RunEvent::WorkerExited { worker, how } => {
                let (o, msg) = self.workers.exited(worker, how, self.now);
                orders.extend(o);
                orders.push(Order::Log(msg));
            }
            RunEvent::RemoteIslandExited {
                host,
                island,
                clean,
                how,
            } => {
                let how = format!("{how} on host {}", self.host_name(host));
                self.island_ended(island, &how, clean, &mut orders);
            }
            RunEvent::RemoteHealth {
                host,
                workers_restarted,
                workers_down,
                note,
            } => {
                if let Some(x) = self.remote_restarts.get_mut(host as usize) {
                    *x = workers_restarted;
                }
                orders.push(Order::Log(format!(
                    "host {}: {note} ({workers_down} sim-worker(s) down)",
                    self.host_name(host)
                )));
            }
            RunEvent::HostDown(h) => self.host_down(h, &mut orders),
            RunEvent::HostUp(h) => {
                if self.is_other_host(h)
                    && self
                        .unreachable
                        .get_mut(h as usize)
                        .and_then(Option::take)
                        .is_some()
                {
                    orders.push(Order::Log(format!(
                        "host {} is reachable again; the run goes on",
                        self.host_name(h)
                    )));
                }
            }
            RunEvent::Tick {
                elapsed,
                interrupted,
            } => self.tick(elapsed, interrupted, &mut orders),
        }
        orders
    }

    fn is_other_host(&self, h: u32) -> bool {
        self.hosts
            .as_ref()
            .is_some_and(|x| h != x.coordinator && (h as usize) < x.names.len())
    }

    fn heard(&mut self, island: u32) {
        let k = island as usize;
        if k < self.island_heard.len() {
            self.island_heard[k] = true;
            self.heard_once[k] = true;
        }
    }

    fn report(&mut self, kind: ReportKind, r: Report, orders: &mut Vec<Order>) {
        if matches!(
            kind,
            ReportKind::Progress | ReportKind::Finished | ReportKind::IslandAlive
        ) {
            self.heard(r.from);
        }
        let res = match kind {
            ReportKind::Progress => {
                if let Some(x) = self.latest.get_mut(r.from as usize) {
                    *x = Some(r);
                }
                self.tracker.progress(
                    r.from,
                    Reported {
                        generation: r.generation,
                        evaluations: r.evaluations,
                        simulations: r.simulations,
                        modules: r.modules,
                        best_fitness: r.best_fitness,
                        reached: r.reached != 0,
                        stall: r.stall,
                    },
                )
            }
            ReportKind::Finished => {
                if let Some(x) = self.latest.get_mut(r.from as usize)
                    && x.is_none_or(|l| l.generation <= r.generation)
                {
                    *x = Some(r);
                }
                if let Some(f) = self.finished.get_mut(r.from as usize) {
                    *f = true;
                }
                self.tracker.finished(r.from)
            }
            ReportKind::WorkerReady => {
                if self.workers.ready(r.from, self.now) {
                    orders.push(Order::WorkerUp(r.from));
                }
                Ok(())
            }
            ReportKind::WorkerAlive => {
                self.workers.alive(r.from);
                self.store_bytes_max = self.store_bytes_max.max(r.store_bytes);
                if let Some(w) = self.worker_plans.get_mut(r.from as usize) {
                    *w = (w.1, r.simulations);
                }
                Ok(())
            }
            // The coordinator's loop composes checkpoints from these.
            ReportKind::IslandAlive | ReportKind::Saved => Ok(()),
        };
        if let Err(e) = res {
            orders.push(Order::Log(format!("bad report: {e}")));
        }
    }

    fn island_ended(&mut self, i: u32, how: &str, clean: bool, orders: &mut Vec<Order>) {
        if !self.running.get(i as usize).copied().unwrap_or(false) {
            return;
        }
        self.running[i as usize] = false;
        if !clean && !self.tracker.is_lost(i) {
            orders.push(Order::Log(format!(
                "island {i} died ({how}); the others go on without it"
            )));
            self.faults.islands_lost.push(i);
            let _ = self.tracker.lost(i);
            orders.push(Order::IslandLost(i));
        }
    }

    fn host_down(&mut self, h: u32, orders: &mut Vec<Order>) {
        if !self.is_other_host(h) || self.unreachable[h as usize].is_some() {
            return;
        }
        // The time is that of the next tick: the host is down from the latest tick on.
        self.unreachable[h as usize] = Some(self.now);
        let grace = self.hosts.as_ref().map_or(0.0, |x| x.grace_s);
        let then = if self.deterministic {
            "the run waits for its migrants, and gives its islands up after"
        } else {
            "the others go on; its islands are given up after"
        };
        orders.push(Order::Log(format!(
            "host {} is unreachable (its lease expired); {then} {grace} s",
            self.host_name(h)
        )));
    }

    fn tick(&mut self, elapsed: f64, interrupted: bool, orders: &mut Vec<Order>) {
        self.now = elapsed;
        if self.done {
            return;
        }
        // Hosts unreachable past the grace are given up, with their islands.
        let grace = self.hosts.as_ref().map_or(0.0, |x| x.grace_s);
        for h in 0..self.unreachable.len() {
            if !self.unreachable[h].is_some_and(|t| elapsed - t >= grace) {
                continue;
            }
            self.unreachable[h] = None;
            let name = self.host_name(h as u32);
            let its = self
                .hosts
                .as_ref()
                .and_then(|x| x.islands.get(h).cloned())
                .unwrap_or_default();
            orders.push(Order::Log(format!(
                "host {name} lost (unreachable for {grace} s): its islands {its:?} are given up; the run goes on"
            )));
            orders.push(Order::GiveUpHost(h as u32));
            self.faults.hosts_lost.push(name.clone());
            for i in its {
                self.island_ended(i, &format!("host {name} lost"), false, orders);
            }
        }
        orders.extend(self.workers.tick(elapsed));
        self.silent_islands(orders);
        if !self.running.iter().any(|&r| r) && !self.tracker.all_done() {
            // Every island is gone without finishing.
            for i in 0..self.islands {
                let _ = self.tracker.lost(i);
            }
        }
        if self.stop.is_none() {
            if interrupted {
                self.stop_now(StopReason::Interrupted, orders);
            } else if self.wall_seconds.is_some_and(|w| elapsed >= w) {
                self.stop_now(StopReason::WallTime, orders);
            } else if self.deterministic {
                if let Some((g, reason)) = self.tracker.stop_generation() {
                    self.stop = Some((Some(g), reason));
                    orders.push(Order::StopAt(g));
                }
            } else if let Some(reason) = self.tracker.stop_now() {
                self.stop_now(reason, orders);
            }
            if self.stop.is_none() && self.local_islands && self.workers.exhausted() {
                orders.push(Order::Log("no sim-worker left: stopping".to_string()));
                self.stop_now(StopReason::Interrupted, orders);
            }
        }
        if self.tracker.all_done() {
            self.done = true;
            orders.push(Order::ShutDown("every island finished".to_string()));
            return;
        }
        if self.stop.is_some() {
            let t = *self.stopped_at.get_or_insert(elapsed);
            if elapsed - t > STOP_TIMEOUT_S {
                self.done = true;
                let msg = format!(
                    "islands did not finish within {STOP_TIMEOUT_S} s of the stop: shutting them down"
                );
                orders.push(Order::Log(msg.clone()));
                orders.push(Order::ShutDown(msg));
            }
        }
    }

    /// Islands silent for long: given up past the island deadline, else the run says it
    /// waits for them (every [`SILENT_NOTE_S`]). Islands of an unreachable host are the host
    /// grace's to give up.
    fn silent_islands(&mut self, orders: &mut Vec<Order>) {
        let now = self.now;
        for i in 0..self.islands {
            let k = i as usize;
            if std::mem::take(&mut self.island_heard[k]) || self.island_seen[k].is_none() {
                self.island_seen[k] = Some(now);
            }
            if !self.running[k] || self.finished[k] || self.tracker.is_lost(i) {
                continue;
            }
            let on_unreachable_host = self.hosts.as_ref().is_some_and(|h| {
                h.islands
                    .iter()
                    .position(|its| its.contains(&i))
                    .is_some_and(|host| self.unreachable.get(host).copied().flatten().is_some())
            });
            if on_unreachable_host {
                continue;
            }
            let silent = now - self.island_seen[k].unwrap_or(now);
            // An island never heard of is still starting: it gets the start-up time too.
            let grace = if self.heard_once[k] {
                0.0
            } else {
                WORKER_START_S
            };
            let last = self.latest[k].map_or(0, |r| r.generation);
            match self.island_deadline {
                Some(d) if silent > d.max(grace) => {
                    orders.push(Order::Log(format!(
                        "island {i} silent for {silent:.1} s (stopped or hung) after generation {last}: given up as lost (--island-deadline {d})"
                    )));
                    orders.push(Order::KillIsland(i));
                    self.island_ended(i, "silent past --island-deadline", false, orders);
                }
                _ if silent > SILENT_NOTE_S.max(grace)
                    && now - self.silent_noted[k] >= SILENT_NOTE_S =>
                {
                    self.silent_noted[k] = now;
                    let waits = if self.deterministic {
                        "the run waits for it (its neighbours wait at their barrier)"
                    } else {
                        "the run waits for it to finish"
                    };
                    orders.push(Order::Log(format!(
                        "island {i} silent for {silent:.0} s after generation {last}; {waits}; --island-deadline S gives it up"
                    )));
                }
                _ => {}
            }
        }
    }

    fn stop_now(&mut self, reason: StopReason, orders: &mut Vec<Order>) {
        self.stop = Some((None, reason));
        orders.push(Order::StopNow);
    }

    /// The run's result once it is over: the best plan as of the stop, totals, history,
    /// improvements, and the faults (with this host's islands', the other hosts' and the
    /// network's counts); `how` says how it ran.
    pub fn outcome(&mut self, how: RunInfo, network: Option<NetFaults>) -> Outcome {
        let (at, reason) = match self.stop {
            Some(s) => s,
            None => match self.tracker.stop_generation() {
                Some((g, r)) => (Some(g), r),
                None => (None, StopReason::Interrupted),
            },
        };
        let mut faults = self.faults.clone();
        for r in self.latest.iter().flatten() {
            faults.plans_retried += r.retried;
            faults.plans_quarantined += r.quarantined;
            faults.late_results += r.late_results;
            faults.undelivered += r.undelivered;
            faults.migrants_sent += r.migrants_sent;
            faults.migrants_accepted += r.migrants_accepted;
            faults.migrants_refused += r.migrants_refused;
        }
        // Restarts given, at once or after their back-off.
        faults.workers_restarted =
            self.workers.restarts() + self.remote_restarts.iter().sum::<u32>();
        faults.network = network;
        let t = &self.tracker;
        let (best_island, best) = match t.best_at(at) {
            Some((i, m)) => (Some(i), Some(m.clone())),
            None => (None, None),
        };
        let (evaluations, simulations) = t.totals_at(at);
        let generations = at.unwrap_or_else(|| {
            self.latest
                .iter()
                .flatten()
                .map(|r| r.generation)
                .max()
                .unwrap_or(0)
        });
        let improvements = (0..self.islands)
            .flat_map(|i| {
                let bests = t.bests(i);
                bests
                    .iter()
                    .enumerate()
                    .skip(1)
                    .filter(|(_, (g, _))| *g <= generations)
                    .map(move |(k, (g, m))| (i, *g, Some(bests[k - 1].1.clone()), m.clone()))
            })
            .collect();
        Outcome {
            islands: self.islands,
            mode: how.mode,
            workers: how.workers,
            run: how.run,
            history: t.best_history(generations),
            first_success: t.first_success(),
            improvements,
            best,
            best_island,
            reason,
            generations,
            evaluations,
            simulations,
            modules: t.modules_at(at),
            faults: Some(faults),
            incremental: crate::planfile::IncrementalFigures {
                enabled: false,
                modules_applied: self.latest.iter().flatten().map(|r| r.applied).sum(),
                plans_resumed: self.latest.iter().flatten().map(|r| r.resumed).sum(),
                store_bytes_max: self.store_bytes_max,
                store_bound: 0,
            },
            first_generation: None,
            decided: None,
        }
    }
}

/// How a run on processes ran, for its [`Outcome`].
#[derive(Debug, Clone)]
pub struct RunInfo {
    /// `deterministic` or `async`.
    pub mode: String,
    /// Sim-workers over every host.
    pub workers: u32,
    pub run: Option<String>,
}

/// What an agent's loop sees.
#[derive(Debug, Clone)]
pub enum AgentEvent {
    /// A report of this host's processes (worker readiness, islands finishing), by kind.
    Report(ReportKind, Report),
    /// The coordinator's order.
    Control(Control),
    HostDown(u32),
    HostUp(u32),
    WorkerExited {
        worker: u32,
        how: ExitHow,
    },
    IslandExited {
        island: u32,
        how: ExitHow,
    },
    Tick {
        elapsed: f64,
        interrupted: bool,
    },
}

/// An agent's decisions over its host's part of a run.
#[derive(Debug)]
pub struct AgentSupervisor {
    run: u64,
    coordinator: u32,
    grace_s: f64,
    finished: BTreeSet<u32>,
    coordinator_down: Option<f64>,
    now: f64,
    workers: WorkerWatch,
    done: bool,
}

impl AgentSupervisor {
    /// Host part of run `run` with `workers` slots (hung after `worker_deadline` seconds of
    /// silence); the coordinator is host `coordinator`.
    pub fn new(
        run: u64,
        coordinator: u32,
        grace_s: f64,
        workers: u32,
        worker_deadline: f64,
    ) -> AgentSupervisor {
        AgentSupervisor {
            run,
            coordinator,
            grace_s,
            finished: BTreeSet::new(),
            coordinator_down: None,
            now: 0.0,
            workers: WorkerWatch::new(workers, MAX_RESTARTS, worker_deadline),
            done: false,
        }
    }

    pub fn is_done(&self) -> bool {
        self.done
    }

    /// Whether the coordinator's host is unreachable now.
    pub fn coordinator_down(&self) -> bool {
        self.coordinator_down.is_some()
    }

    fn health(&self, note: String) -> Order {
        Order::Health {
            workers_restarted: self.workers.restarts(),
            workers_down: self.workers.down(),
            note,
        }
    }

    fn shut_down(&mut self, why: String) -> Vec<Order> {
        self.done = true;
        vec![Order::ShutDown(why)]
    }

    /// Takes one event; returns what to do.
    pub fn on(&mut self, event: AgentEvent) -> Vec<Order> {
        if self.done {
            return Vec::new();
        }
        match event {
            AgentEvent::Report(ReportKind::WorkerReady, r) => {
                if self.workers.ready(r.from, self.now) {
                    vec![
                        Order::WorkerUp(r.from),
                        self.health(format!("sim-worker {} is ready again", r.from)),
                    ]
                } else {
                    Vec::new()
                }
            }
            AgentEvent::Report(ReportKind::Finished, r) => {
                self.finished.insert(r.from);
                Vec::new()
            }
            AgentEvent::Report(ReportKind::WorkerAlive, r) => {
                self.workers.alive(r.from);
                Vec::new()
            }
            AgentEvent::Report(
                ReportKind::Progress | ReportKind::IslandAlive | ReportKind::Saved,
                _,
            ) => Vec::new(),
            AgentEvent::Control(c) => {
                match c.kind_for(self.run) {
                    Some(ControlKind::Shutdown) => {
                        self.shut_down("shut down by the coordinator".to_string())
                    }
                    // Given up by the coordinator (silent past its deadline): if it is one of
                    // this host's, it goes.
                    Some(ControlKind::IslandLost) => vec![Order::KillIsland(c.target)],
                    _ => Vec::new(),
                }
            }
            AgentEvent::HostDown(h) if h == self.coordinator && self.coordinator_down.is_none() => {
                self.coordinator_down = Some(self.now);
                vec![Order::Log(format!(
                    "the coordinator's host is unreachable; the islands go on, and stop after {} s without it",
                    self.grace_s
                ))]
            }
            AgentEvent::HostUp(h) if h == self.coordinator && self.coordinator_down.is_some() => {
                self.coordinator_down = None;
                vec![Order::Log(
                    "the coordinator's host is reachable again".to_string(),
                )]
            }
            AgentEvent::HostDown(_) | AgentEvent::HostUp(_) => Vec::new(),
            AgentEvent::WorkerExited { worker, how } => {
                let (mut orders, msg) = self.workers.exited(worker, how, self.now);
                orders.push(Order::Log(msg.clone()));
                orders.push(self.health(msg));
                orders
            }
            AgentEvent::IslandExited { island, how } => {
                let clean = self.finished.contains(&island);
                let mut orders = Vec::new();
                if !clean {
                    orders.push(Order::Log(format!("island {island} died ({how})")));
                }
                orders.push(Order::Exited {
                    island,
                    clean,
                    how: how.to_string(),
                });
                orders
            }
            AgentEvent::Tick {
                elapsed,
                interrupted,
            } => {
                self.now = elapsed;
                if interrupted {
                    return self.shut_down("interrupted".to_string());
                }
                if self
                    .coordinator_down
                    .is_some_and(|t| elapsed - t >= self.grace_s)
                {
                    let why = format!(
                        "the coordinator's host has been unreachable for {} s: stopping",
                        self.grace_s
                    );
                    return self.shut_down(why);
                }
                let mut orders = self.workers.tick(elapsed);
                if orders.iter().any(|o| matches!(o, Order::RestartWorker(_))) {
                    orders.push(self.health("restarting a sim-worker after its back-off".into()));
                }
                orders
            }
        }
    }
}

/// Which side of a run a host's bridge is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    Coordinator,
    Agent,
}

/// Why a message from another host was refused: what it was, a short reason, the detail.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Refused {
    pub what: &'static str,
    pub reason: &'static str,
    pub detail: String,
}

/// The rules a bridge admits messages from other hosts by.
#[derive(Debug, Clone)]
pub struct Admission {
    pub map: HostMap,
    /// This host.
    pub me: u32,
    pub side: Side,
    /// What a plan from the network must satisfy.
    pub rules: PlanRules,
}

impl Admission {
    /// Island `island` must be run by host `host`: the one host-ownership check.
    fn owned(&self, island: u32, host: u32, what: &'static str) -> Result<(), Refused> {
        if self.map.owner(island) == Some(host) {
            return Ok(());
        }
        let (reason, detail) = if host == self.me {
            (
                "not_here",
                format!("for island {island}, which this host does not run"),
            )
        } else {
            (
                "not_theirs",
                format!("of island {island}, which host {host} does not run"),
            )
        };
        Err(Refused {
            what,
            reason,
            detail,
        })
    }

    fn plan(
        &self,
        header: &PlanHeader,
        genes: &[u16],
        kind: MessageKind,
        what: &'static str,
    ) -> Result<(), Refused> {
        check_plan(header, genes, kind, &self.rules).map_err(|why| Refused {
            what,
            reason: why.name(),
            detail: why.to_string(),
        })
    }

    /// Whether `body`, which host `from` sent (the envelope's own checks passed), may be
    /// handed on: the body unchanged, or why it is refused. The caller knows `from`.
    pub fn admit(&self, from: u32, body: Body) -> Result<Body, Refused> {
        match &body {
            Body::Migrant { header, genes } => {
                self.plan(header, genes, MessageKind::Migrant, "migrant")?;
                self.owned(header.island, from, "migrant")?;
                self.owned(header.to, self.me, "migrant")?;
            }
            Body::Best { header, genes } => {
                self.plan(header, genes, MessageKind::Best, "best plan")?;
                self.owned(header.island, from, "best plan")?;
            }
            Body::Report(r) => self.owned(r.from, from, "report")?,
            Body::Control(_) if from != self.map.coordinator => {
                return Err(Refused {
                    what: "control",
                    reason: "not_coordinator",
                    detail: "orders come from the coordinator's host only".to_string(),
                });
            }
            Body::Exited { island, .. } => self.owned(*island, from, "exit report")?,
            Body::State { island, .. } => self.owned(*island, from, "island state")?,
            Body::Control(_) | Body::Health { .. } | Body::Ack { .. } => {}
        }
        // What each side takes: a coordinator takes no orders, an agent no bests or reports.
        let for_coordinator = matches!(
            body,
            Body::Best { .. }
                | Body::Report(_)
                | Body::Exited { .. }
                | Body::Health { .. }
                | Body::State { .. }
        );
        let wrong_side = match self.side {
            Side::Coordinator => matches!(body, Body::Control(_)),
            Side::Agent => for_coordinator,
        };
        if wrong_side {
            return Err(Refused {
                what: "message",
                reason: "wrong_side",
                detail: format!("not for the {:?} side of the run", self.side).to_lowercase(),
            });
        }
        Ok(body)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use selfplan_proto::PROTOCOL_VERSION;
    use selfplan_proto::wire::PlanHeader;
    use selfplan_proto::{Evaluation, ModuleId};

    const RUN: u64 = 7;
    const KILLED: ExitHow = ExitHow {
        code: None,
        signal: Some(9),
    };
    const CLEAN: ExitHow = ExitHow {
        code: Some(0),
        signal: None,
    };

    fn rules() -> StopRules {
        StopRules {
            max_generations: Some(100),
            max_evaluations: None,
            stop_on_goal: true,
            stall_generations: None,
            max_wall_seconds: None,
        }
    }

    fn report(kind: ReportKind, from: u32, generation: u64, reached: bool) -> RunEvent {
        RunEvent::Report(
            kind,
            Report {
                version: PROTOCOL_VERSION,
                kind: kind as u16,
                from,
                run: RUN,
                generation,
                evaluations: 10 * generation,
                best_fitness: generation as f64,
                reached: u8::from(reached),
                ..Report::default()
            },
        )
    }

    fn summary(sup: &mut RunSupervisor) -> Outcome {
        let how = RunInfo {
            mode: "deterministic".into(),
            workers: 1,
            run: None,
        };
        sup.outcome(how, None)
    }

    fn faults(sup: &mut RunSupervisor) -> Faults {
        summary(sup)
            .faults
            .expect("a run on processes counts its faults")
    }

    fn tick(sup: &mut RunSupervisor, elapsed: f64) -> Vec<Order> {
        sup.on(RunEvent::Tick {
            elapsed,
            interrupted: false,
        })
    }

    fn two_hosts() -> Hosts {
        Hosts {
            names: vec!["a".into(), "b".into()],
            islands: vec![vec![0], vec![1]],
            coordinator: 0,
            grace_s: 10.0,
        }
    }

    #[test]
    fn a_stop_rule_holding_on_one_island_first_stops_everyone_at_that_generation() {
        let mut sup = RunSupervisor::new(2, true, 2, rules(), true, None, Deadlines::default());
        for g in 1..=3 {
            sup.on(report(ReportKind::Progress, 0, g, g == 3));
        }
        // Island 1 is behind: the stop waits until its state at generation 3 is known.
        sup.on(report(ReportKind::Progress, 1, 1, false));
        assert!(!tick(&mut sup, 1.0).contains(&Order::StopAt(3)));
        sup.on(report(ReportKind::Progress, 1, 2, false));
        sup.on(report(ReportKind::Progress, 1, 3, false));
        let orders = tick(&mut sup, 2.0);
        assert!(orders.contains(&Order::StopAt(3)), "{orders:?}");
        // Given once.
        assert!(!tick(&mut sup, 3.0).contains(&Order::StopAt(3)));
        sup.on(report(ReportKind::Finished, 0, 3, true));
        sup.on(report(ReportKind::Finished, 1, 3, false));
        let orders = tick(&mut sup, 4.0);
        assert!(
            matches!(orders.last(), Some(Order::ShutDown(_))),
            "{orders:?}"
        );
        let s = summary(&mut sup);
        assert_eq!((s.generations, s.reason), (3, StopReason::Goal));
        assert_eq!(s.evaluations, 60);
    }

    #[test]
    fn a_worker_dying_three_times_is_restarted_each_time_then_stays_down_past_the_limit() {
        let mut w = WorkerWatch::new(1, 3, 10.0);
        for k in 1..=3 {
            // Far apart: no back-off.
            let t = 100.0 * f64::from(k);
            let (orders, msg) = w.exited(0, KILLED, t);
            assert_eq!(
                orders,
                vec![Order::WorkerLost(0, false), Order::RestartWorker(0)]
            );
            assert!(msg.contains("restarting"), "{msg}");
            assert_eq!(w.restarts(), k);
            assert_eq!(w.down(), 1);
            assert!(w.ready(0, t + 1.0), "a restarted worker comes back");
            assert!(!w.ready(0, t + 1.0), "only once");
        }
        let (orders, msg) = w.exited(0, KILLED, 1000.0);
        assert_eq!(orders, vec![Order::WorkerLost(0, false)]);
        assert!(msg.contains("stays down"), "{msg}");
        assert!(w.exhausted());
    }

    #[test]
    fn the_run_stops_when_no_worker_is_left() {
        let mut sup = RunSupervisor::new(1, true, 1, rules(), true, None, Deadlines::default());
        sup.workers = WorkerWatch::new(1, 0, 10.0);
        let orders = sup.on(RunEvent::WorkerExited {
            worker: 0,
            how: KILLED,
        });
        assert_eq!(orders[0], Order::WorkerLost(0, false));
        assert!(tick(&mut sup, 1.0).contains(&Order::StopNow));
    }

    #[test]
    fn a_restarted_worker_that_reports_ready_is_announced_once() {
        let mut sup = RunSupervisor::new(1, true, 2, rules(), true, None, Deadlines::default());
        let orders = sup.on(RunEvent::WorkerExited {
            worker: 1,
            how: ExitHow {
                code: Some(3),
                signal: None,
            },
        });
        assert!(orders.contains(&Order::RestartWorker(1)));
        assert_eq!(
            sup.on(report(ReportKind::WorkerReady, 1, 0, false)),
            vec![Order::WorkerUp(1)]
        );
        assert!(
            sup.on(report(ReportKind::WorkerReady, 1, 0, false))
                .is_empty()
        );
        assert_eq!(faults(&mut sup).workers_restarted, 1);
    }

    #[test]
    fn a_host_lost_then_back_within_grace_keeps_its_islands() {
        let mut sup = RunSupervisor::new(
            2,
            true,
            1,
            rules(),
            true,
            Some(two_hosts()),
            Deadlines::default(),
        );
        tick(&mut sup, 1.0);
        let orders = sup.on(RunEvent::HostDown(1));
        assert!(matches!(&orders[..], [Order::Log(m)] if m.contains("unreachable")));
        tick(&mut sup, 5.0);
        let orders = sup.on(RunEvent::HostUp(1));
        assert!(matches!(&orders[..], [Order::Log(m)] if m.contains("reachable again")));
        let orders = tick(&mut sup, 30.0);
        assert!(!orders.iter().any(|o| matches!(o, Order::GiveUpHost(_))));
        assert!(faults(&mut sup).islands_lost.is_empty());
    }

    #[test]
    fn a_host_lost_past_grace_is_given_up_with_its_islands() {
        let mut sup = RunSupervisor::new(
            2,
            true,
            1,
            rules(),
            true,
            Some(two_hosts()),
            Deadlines::default(),
        );
        tick(&mut sup, 1.0);
        sup.on(RunEvent::HostDown(1));
        assert!(
            !tick(&mut sup, 10.5)
                .iter()
                .any(|o| matches!(o, Order::GiveUpHost(_)))
        );
        let orders = tick(&mut sup, 11.0);
        assert!(orders.contains(&Order::GiveUpHost(1)), "{orders:?}");
        assert!(orders.contains(&Order::IslandLost(1)), "{orders:?}");
        let f = faults(&mut sup);
        assert_eq!(f.hosts_lost, vec!["b".to_string()]);
        assert_eq!(f.islands_lost, vec![1]);
        // The coordinator's own host and unknown hosts are never given up.
        assert!(sup.on(RunEvent::HostDown(0)).is_empty());
        assert!(sup.on(RunEvent::HostDown(9)).is_empty());
    }

    #[test]
    fn an_island_that_exits_after_finishing_is_not_lost_and_one_that_dies_is() {
        let mut sup = RunSupervisor::new(2, true, 1, rules(), true, None, Deadlines::default());
        sup.on(report(ReportKind::Progress, 0, 1, false));
        sup.on(report(ReportKind::Finished, 0, 1, false));
        let orders = sup.on(RunEvent::IslandExited {
            island: 0,
            how: CLEAN,
        });
        assert!(orders.is_empty(), "{orders:?}");
        let orders = sup.on(RunEvent::IslandExited {
            island: 1,
            how: KILLED,
        });
        assert!(orders.contains(&Order::IslandLost(1)), "{orders:?}");
        // A second exit of the same island is ignored.
        assert!(
            sup.on(RunEvent::IslandExited {
                island: 1,
                how: KILLED,
            })
            .is_empty()
        );
    }

    #[test]
    fn interrupt_and_wall_time_stop_now_and_the_stop_times_out() {
        let mut sup = RunSupervisor::new(1, true, 1, rules(), true, None, Deadlines::default());
        let orders = sup.on(RunEvent::Tick {
            elapsed: 0.5,
            interrupted: true,
        });
        assert_eq!(orders, vec![Order::StopNow]);
        assert!(tick(&mut sup, 1.0).is_empty());
        let orders = tick(&mut sup, 1.0 + STOP_TIMEOUT_S + 0.5);
        assert!(
            matches!(orders.last(), Some(Order::ShutDown(_))),
            "{orders:?}"
        );
        assert!(sup.is_done());
        assert_eq!(summary(&mut sup).reason, StopReason::Interrupted);

        let mut wall = RunSupervisor::new(
            1,
            true,
            1,
            StopRules {
                max_wall_seconds: Some(2.0),
                ..rules()
            },
            false,
            None,
            Deadlines::default(),
        );
        assert!(tick(&mut wall, 1.9).is_empty());
        assert_eq!(tick(&mut wall, 2.0), vec![Order::StopNow]);
        assert_eq!(summary(&mut wall).reason, StopReason::WallTime);
    }

    #[test]
    fn orders_become_the_control_messages_of_the_run() {
        let c = Order::StopAt(40).control(RUN).expect("a control");
        assert_eq!((c.kind_for(RUN), c.value), (Some(ControlKind::StopAt), 40));
        assert_eq!(Order::IslandLost(3).control(RUN).map(|c| c.target), Some(3));
        assert!(Order::RestartWorker(1).control(RUN).is_none());
        assert!(Order::Log("x".into()).control(RUN).is_none());
    }

    #[test]
    fn an_agent_stops_after_its_coordinator_is_gone_past_grace_not_before() {
        let mut a = AgentSupervisor::new(RUN, 0, 5.0, 2, 1000.0);
        a.on(AgentEvent::Tick {
            elapsed: 1.0,
            interrupted: false,
        });
        assert_eq!(a.on(AgentEvent::HostDown(0)).len(), 1);
        assert!(a.on(AgentEvent::HostDown(1)).is_empty(), "another host");
        let t = |a: &mut AgentSupervisor, e| {
            a.on(AgentEvent::Tick {
                elapsed: e,
                interrupted: false,
            })
        };
        assert!(t(&mut a, 5.5).is_empty());
        a.on(AgentEvent::HostUp(0));
        assert!(t(&mut a, 7.0).is_empty(), "back within grace");
        a.on(AgentEvent::HostDown(0));
        assert!(t(&mut a, 11.0).is_empty());
        assert!(matches!(&t(&mut a, 12.0)[..], [Order::ShutDown(_)]));
        assert!(a.is_done());
    }

    #[test]
    fn an_agent_reports_its_islands_and_workers_and_obeys_shutdown() {
        let mut a = AgentSupervisor::new(RUN, 0, 5.0, 1, 1000.0);
        let fin = |island| {
            AgentEvent::Report(
                ReportKind::Finished,
                Report {
                    version: PROTOCOL_VERSION,
                    kind: ReportKind::Finished as u16,
                    from: island,
                    run: RUN,
                    ..Report::default()
                },
            )
        };
        a.on(fin(2));
        let o = a.on(AgentEvent::IslandExited {
            island: 2,
            how: CLEAN,
        });
        assert_eq!(
            o,
            vec![Order::Exited {
                island: 2,
                clean: true,
                how: "exit code 0".into()
            }]
        );
        let o = a.on(AgentEvent::IslandExited {
            island: 3,
            how: KILLED,
        });
        assert!(o.contains(&Order::Exited {
            island: 3,
            clean: false,
            how: KILLED.to_string()
        }));
        let o = a.on(AgentEvent::WorkerExited {
            worker: 0,
            how: ExitHow {
                code: None,
                signal: Some(6),
            },
        });
        assert!(o.contains(&Order::RestartWorker(0)));
        assert!(o.iter().any(|x| matches!(
            x,
            Order::Health {
                workers_down: 1,
                ..
            }
        )));
        let ready = AgentEvent::Report(
            ReportKind::WorkerReady,
            Report {
                version: PROTOCOL_VERSION,
                kind: ReportKind::WorkerReady as u16,
                from: 0,
                run: RUN,
                ..Report::default()
            },
        );
        let o = a.on(ready);
        assert_eq!(o[0], Order::WorkerUp(0));
        assert!(matches!(
            &o[1],
            Order::Health {
                workers_down: 0,
                workers_restarted: 1,
                ..
            }
        ));
        let other_run = Control::new(RUN + 1, ControlKind::Shutdown, 0, 0);
        assert!(a.on(AgentEvent::Control(other_run)).is_empty());
        let stop = Control::new(RUN, ControlKind::Shutdown, 0, 0);
        assert!(matches!(
            &a.on(AgentEvent::Control(stop))[..],
            [Order::ShutDown(_)]
        ));
    }

    #[test]
    fn a_worker_dying_at_once_again_and_again_is_restarted_with_growing_back_off() {
        let mut w = WorkerWatch::new(1, 100, 10.0);
        // First quick death: restarted at once.
        let (orders, _) = w.exited(0, KILLED, 1.0);
        assert!(orders.contains(&Order::RestartWorker(0)));
        let mut t = 1.0;
        let mut waits = Vec::new();
        for _ in 0..5 {
            t += 0.01;
            let (orders, msg) = w.exited(0, KILLED, t);
            assert_eq!(orders, vec![Order::WorkerLost(0, false)], "{msg}");
            // Nothing before the back-off is over.
            let start = t;
            assert!(w.tick(t).is_empty());
            loop {
                t += 0.05;
                if w.tick(t).contains(&Order::RestartWorker(0)) {
                    break;
                }
                assert!(
                    t - start < MAX_BACKOFF_S + 1.0,
                    "restarted after its back-off"
                );
            }
            waits.push(t - start);
        }
        assert!(waits.windows(2).all(|p| p[1] > p[0]), "{waits:?}");
    }

    #[test]
    fn a_worker_that_refuses_its_input_is_not_restarted() {
        let mut sup = RunSupervisor::new(1, true, 1, rules(), true, None, Deadlines::default());
        let orders = sup.on(RunEvent::WorkerExited {
            worker: 0,
            how: ExitHow {
                code: Some(2),
                signal: None,
            },
        });
        assert!(!orders.contains(&Order::RestartWorker(0)), "{orders:?}");
        assert!(
            orders
                .iter()
                .any(|o| matches!(o, Order::Log(m) if m.contains("bad input") && m.contains("not restarted"))),
            "{orders:?}"
        );
        // It was the only one: the run stops.
        assert!(tick(&mut sup, 1.0).contains(&Order::StopNow));
    }

    #[test]
    fn a_silent_worker_is_killed_and_one_that_says_it_is_alive_is_not() {
        let deadlines = Deadlines {
            worker: 2.0,
            island: None,
        };
        let mut sup = RunSupervisor::new(1, true, 2, rules(), true, None, deadlines);
        let alive = |w| report(ReportKind::WorkerAlive, w, 0, false);
        for k in 1..=5 {
            let t = f64::from(k) * 0.5;
            tick(&mut sup, t);
            sup.on(alive(0));
            if k <= 2 {
                sup.on(alive(1));
            }
        }
        // Worker 1 last spoke after the tick of 1.0 s, dated by the tick of 1.5 s: at 3.6 s it
        // is hung, worker 0 is not.
        assert!(!tick(&mut sup, 3.4).contains(&Order::KillWorker(1)));
        let orders = tick(&mut sup, 3.6);
        assert!(orders.contains(&Order::KillWorker(1)), "{orders:?}");
        assert!(!orders.contains(&Order::KillWorker(0)), "{orders:?}");
        assert!(!tick(&mut sup, 3.7).contains(&Order::KillWorker(1)), "once");
        // Its death restarts it, and the plan it was on is blamed (it hung); a worker killed by
        // someone else is not, one that crashed is.
        let orders = sup.on(RunEvent::WorkerExited {
            worker: 1,
            how: KILLED,
        });
        assert!(orders.contains(&Order::RestartWorker(1)), "{orders:?}");
        assert!(orders.contains(&Order::WorkerLost(1, true)), "{orders:?}");
        let orders = sup.on(RunEvent::WorkerExited {
            worker: 0,
            how: KILLED,
        });
        assert!(orders.contains(&Order::WorkerLost(0, false)), "{orders:?}");
        let aborted = ExitHow {
            code: None,
            signal: Some(6),
        };
        let orders = sup.on(RunEvent::WorkerExited {
            worker: 0,
            how: aborted,
        });
        assert!(orders.contains(&Order::WorkerLost(0, true)), "{orders:?}");
    }

    #[test]
    fn a_slow_start_up_is_not_silence() {
        // The first tick comes 30 s into the run (64 islands starting on 2 cores): the workers
        // and islands heard of before it are not hung, nor are islands never heard of yet.
        let deadlines = Deadlines {
            worker: 10.0,
            island: Some(20.0),
        };
        let mut sup = RunSupervisor::new(2, true, 2, rules(), true, None, deadlines);
        sup.on(report(ReportKind::WorkerAlive, 0, 0, false));
        let orders = tick(&mut sup, 30.0);
        assert!(
            !orders.iter().any(|o| matches!(
                o,
                Order::KillWorker(_) | Order::KillIsland(_) | Order::Log(_)
            )),
            "{orders:?}"
        );
        sup.on(report(ReportKind::WorkerAlive, 0, 0, false));
        sup.on(report(ReportKind::WorkerAlive, 1, 0, false));
        sup.on(report(ReportKind::IslandAlive, 0, 0, false));
        let orders = tick(&mut sup, 45.0);
        assert!(
            !orders
                .iter()
                .any(|o| matches!(o, Order::KillWorker(_) | Order::KillIsland(_))),
            "{orders:?}"
        );
        // Island 1, never heard of, gets the start-up time before it counts as silent.
        let mut lost_at = None;
        for t in 46..=100 {
            for w in 0..2 {
                sup.on(report(ReportKind::WorkerAlive, w, 0, false));
            }
            sup.on(report(ReportKind::IslandAlive, 0, 0, false));
            let orders = tick(&mut sup, f64::from(t));
            assert!(
                !orders
                    .iter()
                    .any(|o| matches!(o, Order::KillWorker(_) | Order::KillIsland(0))),
                "{orders:?}"
            );
            if orders.contains(&Order::KillIsland(1)) {
                lost_at.get_or_insert(t);
            }
        }
        assert_eq!(lost_at, Some(91), "30 s (first tick) + the start-up time");
    }

    #[test]
    fn a_silent_island_is_waited_for_and_said_so_or_given_up_past_its_deadline() {
        let patient = Deadlines {
            worker: 1000.0,
            island: None,
        };
        let mut waits = RunSupervisor::new(2, true, 1, rules(), true, None, patient);
        waits.on(report(ReportKind::Progress, 0, 20, false));
        waits.on(report(ReportKind::Progress, 1, 20, false));
        let mut notes = 0;
        for k in 1..=60 {
            let t = f64::from(k);
            // Island 0 keeps saying it is alive (waiting at its barrier); island 1 is silent.
            waits.on(report(ReportKind::IslandAlive, 0, 20, false));
            for o in tick(&mut waits, t) {
                assert!(
                    !matches!(o, Order::IslandLost(_) | Order::KillIsland(_)),
                    "{o:?}"
                );
                if let Order::Log(m) = o {
                    assert!(m.starts_with("island 1 silent"), "{m}");
                    assert!(m.contains("waits"), "{m}");
                    notes += 1;
                }
            }
        }
        assert!((4..=6).contains(&notes), "a note every 10 s: {notes}");

        let deadlines = Deadlines {
            worker: 1000.0,
            island: Some(5.0),
        };
        let mut gives_up = RunSupervisor::new(2, true, 1, rules(), true, None, deadlines);
        gives_up.on(report(ReportKind::Progress, 1, 3, false));
        let mut lost_at = None;
        for k in 1..=20 {
            let t = f64::from(k);
            gives_up.on(report(ReportKind::IslandAlive, 0, 3, false));
            let orders = tick(&mut gives_up, t);
            if orders.contains(&Order::IslandLost(1)) {
                assert!(orders.contains(&Order::KillIsland(1)), "{orders:?}");
                lost_at.get_or_insert(t);
            }
            assert!(!orders.contains(&Order::IslandLost(0)), "{orders:?}");
        }
        // Heard of before the first tick (1 s), which dates it: silent past 5 s at 7 s.
        assert_eq!(lost_at, Some(7.0));
        assert_eq!(faults(&mut gives_up).islands_lost, vec![1]);
    }

    #[test]
    fn a_child_killed_by_sigbus_is_reported_as_out_of_shared_memory() {
        let how = ExitHow {
            code: None,
            signal: Some(7),
        };
        assert!(how.to_string().contains("SIGBUS"), "{how}");
        assert!(how.to_string().contains("/dev/shm"), "{how}");
    }

    fn admission(me: u32, side: Side) -> Admission {
        Admission {
            map: HostMap {
                run: "r".into(),
                run_id: RUN,
                names: vec!["a".into(), "b".into()],
                owners: vec![0, 1, 1],
                coordinator: 0,
                lease_ms: 1000,
                grace_s: 5.0,
            },
            me,
            side,
            rules: PlanRules::new(RUN, 3, vec![ModuleId(1), ModuleId(2)], 1, 10),
        }
    }

    fn plan(kind: MessageKind, island: u32, to: u32) -> (PlanHeader, Vec<u16>) {
        let genes = vec![1u16, 2, 1];
        let mut h = PlanHeader::new(kind, RUN, island, 4, 1.5, 2, &genes);
        h.to = to;
        h.set_evaluation(&Evaluation {
            fitness: 1.5,
            executed: 2,
            reached: false,
            energy: 0.0,
            distance: 1.0,
            stop: None,
        });
        (h, genes)
    }

    fn reason(a: &Result<Body, Refused>) -> Option<&'static str> {
        a.as_ref().err().map(|r| r.reason)
    }

    #[test]
    fn the_bridge_admits_what_each_host_may_send_and_names_every_refusal() {
        let coord = admission(0, Side::Coordinator);
        let agent = admission(1, Side::Agent);
        // A migrant from host 1's island 1 to island 0 (host 0): admitted at host 0 only.
        let (h, g) = plan(MessageKind::Migrant, 1, 0);
        let body = || Body::Migrant {
            header: h,
            genes: g.clone(),
        };
        assert!(matches!(coord.admit(1, body()), Ok(Body::Migrant { .. })));
        assert_eq!(reason(&agent.admit(0, body())), Some("not_theirs"));
        // Sent to a host that does not run island 0.
        let (h2, g2) = plan(MessageKind::Migrant, 0, 0);
        let wrong = Body::Migrant {
            header: h2,
            genes: g2,
        };
        assert_eq!(reason(&agent.admit(0, wrong)), Some("not_here"));
        // A plan failing check_plan is refused by its reason.
        let (mut h3, g3) = plan(MessageKind::Migrant, 1, 0);
        h3.run = RUN + 1;
        let foreign = Body::Migrant {
            header: h3,
            genes: g3,
        };
        assert_eq!(reason(&coord.admit(1, foreign)), Some("run"));
        // Bests and reports of islands the sender does not run.
        let (hb, gb) = plan(MessageKind::Best, 0, 0);
        let best = Body::Best {
            header: hb,
            genes: gb,
        };
        assert_eq!(reason(&coord.admit(1, best)), Some("not_theirs"));
        let (hb, gb) = plan(MessageKind::Best, 2, 0);
        let best = Body::Best {
            header: hb,
            genes: gb,
        };
        assert!(matches!(
            coord.admit(1, best.clone()),
            Ok(Body::Best { .. })
        ));
        assert_eq!(reason(&agent.admit(0, best)), Some("not_theirs"));
        let r = Report {
            from: 0,
            ..Report::default()
        };
        assert_eq!(reason(&coord.admit(1, Body::Report(r))), Some("not_theirs"));
        // Orders come from the coordinator's host, to agents.
        let c = Control::new(RUN, ControlKind::StopNow, 0, 0);
        assert_eq!(
            reason(&agent.admit(1, Body::Control(c))),
            Some("not_coordinator")
        );
        assert!(matches!(
            agent.admit(0, Body::Control(c)),
            Ok(Body::Control(_))
        ));
        assert_eq!(
            reason(&coord.admit(0, Body::Control(c))),
            Some("wrong_side")
        );
        let exited = Body::Exited {
            island: 0,
            clean: true,
            how: String::new(),
        };
        assert_eq!(reason(&coord.admit(1, exited)), Some("not_theirs"));
        assert_eq!(
            coord.admit(1, Body::Ack { next: 3 }),
            Ok(Body::Ack { next: 3 })
        );
    }
}
