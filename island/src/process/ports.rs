//! The island process's iceoryx2 ports: the sim-workers' work services, its results and inbox,
//! its neighbours' inboxes, the coordinator's best, report and control services, and the
//! wake-up events; and the migrants waiting for a neighbour to take them.

use super::IslandError;
use crate::IslandSpec;
use selfplan_proto::services::{
    self as ipc, ControlSubscriber, PlanPorts, PlanPublisher, PlanSubscriber, ReportPublisher,
    ResultSubscriber, WakeListener, WakeNotifier,
};
use selfplan_proto::{Plan, PlanHeader, Wake};
use std::collections::{BTreeMap, BTreeSet, VecDeque};

pub(super) struct Ports {
    /// Each worker's work service (to see at start-up when it has subscribed), publisher and
    /// wake-up event.
    pub work: Vec<(PlanPorts, PlanPublisher, WakeNotifier)>,
    pub results: ResultSubscriber,
    pub inbox: PlanSubscriber,
    outbox: BTreeMap<u32, (PlanPublisher, WakeNotifier)>,
    /// Migrants not yet delivered (their island not subscribed yet, or its buffer full).
    pub outgoing: VecDeque<(PlanHeader, Vec<u16>)>,
    waiting_logged: bool,
    pub best: PlanPublisher,
    pub report: ReportPublisher,
    pub coordinator: WakeNotifier,
    pub control: ControlSubscriber,
}

impl Ports {
    /// Island `id`'s ports in the run `spec` belongs to, and the event that wakes it.
    pub fn open(spec: &IslandSpec, id: u32) -> Result<(Ports, WakeListener), IslandError> {
        let layout = &spec.layout;
        let node = ipc::create_node(&format!("selfplan-island-{id}"))?;
        let mut work = Vec::new();
        for w in 0..layout.workers {
            let service = layout.work(&node, w)?;
            let publisher = service.publisher()?;
            let wake = layout.wake(&node, Wake::Worker(w))?.notifier()?;
            work.push((service, publisher, wake));
        }
        let mut outbox = BTreeMap::new();
        let topology = &spec.search.migration.topology;
        for to in topology.neighbours(id, layout.islands) {
            let p = layout.inbox(&node, to)?.publisher()?;
            outbox.insert(to, (p, layout.wake(&node, Wake::Island(to))?.notifier()?));
        }
        let ports = Ports {
            work,
            results: layout.results(&node, id)?.subscriber()?,
            inbox: layout.inbox(&node, id)?.subscriber()?,
            outbox,
            outgoing: VecDeque::new(),
            waiting_logged: false,
            best: layout.best(&node)?.publisher()?,
            report: layout.report(&node)?.publisher()?,
            coordinator: layout.wake(&node, Wake::Coordinator)?.notifier()?,
            control: layout.control(&node)?.subscriber()?,
        };
        let listener = layout.wake(&node, Wake::Island(id))?.listener()?;
        Ok((ports, listener))
    }

    /// Sends the migrants waiting to the islands in `destinations`. One that finds no
    /// subscriber (its island is still starting) or a full buffer (its island is far behind)
    /// waits and goes again at the next call; one whose island is no longer a destination
    /// (reported lost) is given up. Returns what was sent or given up: (header, length, the
    /// time it was sent in microseconds since the Unix epoch, 0 if given up).
    pub fn send_migrants(
        &mut self,
        me: u32,
        destinations: &BTreeSet<u32>,
    ) -> Vec<(PlanHeader, usize, u64)> {
        let mut woken: Vec<u32> = Vec::new();
        let mut done = Vec::new();
        for _ in 0..self.outgoing.len() {
            let Some((h, genes)) = self.outgoing.pop_front() else {
                break;
            };
            let t_us = match self.outbox.get(&h.to) {
                Some((publisher, _)) if destinations.contains(&h.to) => {
                    match ipc::send_plan(publisher, h, &genes) {
                        Ok(n) if n > 0 => super::log::unix_micros(),
                        other => {
                            if !self.waiting_logged {
                                tracing::info!(island = me, to = h.to, "migrant waits: {other:?}");
                                self.waiting_logged = true;
                            }
                            self.outgoing.push_back((h, genes));
                            continue;
                        }
                    }
                }
                _ => 0,
            };
            if t_us > 0 && !woken.contains(&h.to) {
                woken.push(h.to);
            }
            done.push((h, genes.len(), t_us));
        }
        for to in woken {
            if let Some((_, wake)) = self.outbox.get(&to)
                && let Err(e) = wake.notify()
            {
                tracing::warn!(island = me, to, "cannot wake island: {e:?}");
            }
        }
        done
    }

    /// Sends a plan to worker `w` (and leaves its wake-up to the caller); the error says why it
    /// reached nobody.
    pub fn send_work(&self, w: u32, header: PlanHeader, plan: &Plan) -> Result<(), String> {
        let Some((_, publisher, _)) = self.work.get(w as usize) else {
            return Err(format!("no worker {w}"));
        };
        match ipc::send_plan_ids(publisher, header, plan) {
            Ok(0) => Err("no subscriber".into()),
            Ok(_) => Ok(()),
            Err(e) => Err(e),
        }
    }
}
