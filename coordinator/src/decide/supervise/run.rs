//! [`RunSupervisor`]: the coordinator's decisions over a run, as a state machine of
//! (state, [`RunEvent`]) -> orders; its figures at the end ([`RunFigures`]) are what the
//! coordinator makes the search's outcome of.

use super::workers::WorkerWatch;
use super::{ExitHow, MAX_RESTARTS, Order, SILENT_NOTE_S, STOP_TIMEOUT_S, WORKER_START_S};
use crate::decide::tracker::{Reported, RunTracker};
use crate::run::outcome::Faults;
use selfplan_island::{Member, StopReason, StopRules};
use selfplan_proto::wire::{Report, ReportKind};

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
    /// The command line's defaults.
    fn default() -> Self {
        Deadlines {
            worker: crate::run::flags::DEFAULT_WORKER_DEADLINE_S,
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
    /// The run's stopping rules (the clock's: interrupt and wall time; the tracker holds them
    /// too for the generation rules).
    rules: StopRules,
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
    pub(super) workers: WorkerWatch,
    faults: Faults,
    /// Seconds since the start, as of the latest tick.
    now: f64,
    done: bool,
}

impl RunSupervisor {
    /// A run of `islands` islands (`local_islands` of them on this host) with this host's
    /// `workers`, stopping by `rules` (their wall time included), across `hosts` if given, with the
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
            rules,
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
    pub fn summary(&mut self) -> crate::decide::progress::Summary {
        let decided =
            self.stop.is_some() || (self.deterministic && self.tracker.stop_generation().is_some());
        let g = (0..self.islands)
            .filter(|&i| !self.tracker.is_lost(i))
            .map(|i| self.tracker.latest(i).map_or(0, |r| r.generation))
            .min()
            .unwrap_or(0);
        let (evaluations, _) = self.tracker.totals_at(Some(g));
        crate::decide::progress::Summary {
            generation: g,
            evaluations,
            best: self
                .tracker
                .best_at(Some(g))
                .map(|(i, m)| crate::decide::progress::Best::of(i, m)),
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
            if let Some(reason) = self.rules.clock_reason(elapsed, interrupted) {
                self.stop_now(reason, orders);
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

    /// The run's figures once it is over: the best plan as of the stop, totals, history,
    /// improvements, and the faults (this host's islands' and the other hosts' counts).
    pub fn figures(&mut self) -> RunFigures {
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
        RunFigures {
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
            faults,
            modules_applied: self.latest.iter().flatten().map(|r| r.applied).sum(),
            plans_resumed: self.latest.iter().flatten().map(|r| r.resumed).sum(),
            store_bytes_max: self.store_bytes_max,
        }
    }
}

/// What a run on processes found, as its supervisor saw it; the coordinator makes the search's
/// outcome of it.
#[derive(Debug, Clone)]
pub struct RunFigures {
    /// Best fitness over all islands after each generation up to the stop.
    pub history: Vec<f64>,
    pub first_success: Option<(u64, u64)>,
    /// Every improvement of an island's best plan: (island, generation, old, new).
    pub improvements: Vec<(u32, u64, Option<Member>, Member)>,
    pub best: Option<Member>,
    pub best_island: Option<u32>,
    pub reason: StopReason,
    pub generations: u64,
    pub evaluations: u64,
    pub simulations: u64,
    pub modules: u64,
    pub faults: Faults,
    /// Modules the workers applied and plans resumed from kept states, as last reported.
    pub modules_applied: u64,
    pub plans_resumed: u64,
    /// The most bytes a worker said its state store held.
    pub store_bytes_max: u64,
}
