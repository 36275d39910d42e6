//! [`AgentSupervisor`]: an agent's decisions over its host's part of a run, as a state machine
//! of (state, [`AgentEvent`]) -> orders.

use super::workers::WorkerWatch;
use super::{ExitHow, MAX_RESTARTS, Order};
use selfplan_proto::wire::{Control, ControlKind, Report, ReportKind};
use std::collections::BTreeSet;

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
