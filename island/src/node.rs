//! [`IslandNode`]: one island of a run as a pure state machine, `on(event) -> actions`. It owns
//! the population ([`Island`]), the dispatch of its plans to sim-workers ([`Dispatch`]) and the
//! migrants that arrived for its barriers ([`Arrivals`]), and it holds the one implementation
//! of the generation -> barrier -> migration -> stop sequence. Events: results of simulations,
//! migrants, the coordinator's control, sends that reached nobody, ticks with the time given.
//! Actions: plans to evaluate, migrants to send, reports and best plans for the coordinator,
//! states to save, log notes. No clock, no I/O: the island process wires it to iceoryx2
//! ([`crate::process`]) and the in-process search to an evaluator and an in-memory exchange
//! ([`crate::search`]), so both modes run the same sequence.

use crate::dispatch::{Assignment, Dispatch, Verdict};
use crate::exchange::{Arrivals, MigrantRefusal};
use crate::island::{Island, Member};
use crate::params::GaError;
use crate::spec::IslandSpec;
use selfplan_proto::wire::{ControlKind, Report, ReportKind};
use selfplan_proto::{
    Evaluation, MessageKind, ModuleId, PROTOCOL_VERSION, Plan, PlanHeader, plan_hash_ids,
};
use std::collections::{BTreeSet, HashMap};
use std::time::Duration;

/// Where the island is in its generation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// Its batch is being simulated.
    Evaluating,
    /// Generation completed; waiting for this generation's migrants.
    Barrier(u64),
    /// Stopped evolving; waiting to be shut down.
    Finished,
}

/// What happens to a node.
pub enum Event<'a> {
    /// A sim-worker's result for plan `index` of `generation`'s batch, attempt `attempt`;
    /// `applied` modules were applied (the rest resumed from kept states), `resumed` whether
    /// it started from a kept state.
    Result {
        generation: u64,
        index: u32,
        attempt: u32,
        worker: u32,
        eval: Evaluation,
        applied: u32,
        resumed: bool,
    },
    /// A migrant as received (header and genes), and the simulator that judges it: it is
    /// simulated again before it may compete (a received fitness is never believed).
    Migrant {
        header: &'a PlanHeader,
        genes: &'a [u16],
        simulate: &'a mut dyn FnMut(&[ModuleId]) -> Evaluation,
    },
    /// The coordinator's order (the transport handles `Shutdown` itself).
    Control {
        kind: ControlKind,
        target: u32,
        value: u64,
    },
    /// A send of [`Action::Evaluate`] reached no worker.
    Undelivered { assignment: Assignment, why: String },
    /// Time passed (`now` since the node started): deadlines are looked at, and the island
    /// advances as far as it can.
    Tick { now: Duration },
}

impl std::fmt::Debug for Event<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Event::Result {
                generation,
                index,
                worker,
                ..
            } => f
                .debug_struct("Result")
                .field("generation", generation)
                .field("index", index)
                .field("worker", worker)
                .finish_non_exhaustive(),
            Event::Migrant { header, .. } => f
                .debug_struct("Migrant")
                .field("header", header)
                .finish_non_exhaustive(),
            Event::Control {
                kind,
                target,
                value,
            } => f
                .debug_struct("Control")
                .field("kind", kind)
                .field("target", target)
                .field("value", value)
                .finish(),
            Event::Undelivered { assignment, why } => f
                .debug_struct("Undelivered")
                .field("assignment", assignment)
                .field("why", why)
                .finish(),
            Event::Tick { now } => f.debug_struct("Tick").field("now", now).finish(),
        }
    }
}

/// What a node asks its transport to do, in order.
#[derive(Debug, Clone)]
pub enum Action {
    /// Send plan `assignment.index` of `generation`'s batch ([`IslandNode::batch_plan`]) to
    /// worker `assignment.worker`.
    Evaluate {
        generation: u64,
        assignment: Assignment,
    },
    /// Send a migrant to island `header.to`.
    Migrate { header: PlanHeader, genes: Vec<u16> },
    /// Tell the coordinator (the transport fills in its own counters: migrants sent,
    /// undelivered messages).
    Report(Report),
    /// The island's best plan improved: tell the coordinator.
    Best { header: PlanHeader, plan: Plan },
    /// The island's state after `generation`, before it breeds: for a checkpoint.
    Save {
        generation: u64,
        island: Box<Island>,
    },
    /// A line for the island's log.
    Note(Note),
}

/// What a node's log says (the island process writes it as JSON lines).
#[derive(Debug, Clone)]
pub enum Note {
    /// A worker held plans past the deadline: they go to the others.
    WorkerHung(u32),
    /// A worker died; `taken_back` plans it held go to the others.
    WorkerLost { worker: u32, taken_back: usize },
    /// A plan could not be sent to a worker.
    Undelivered { worker: u32, why: String },
    /// A migrant passed its checks and waits for its barrier.
    Arrived(PlanHeader),
    /// A migrant was refused on arrival.
    Refused {
        header: PlanHeader,
        plan_hash: u64,
        len: usize,
        why: MigrantRefusal,
    },
    /// A migrant competed at its barrier: accepted or not, and why not.
    Received {
        from: u32,
        generation: u64,
        order: usize,
        plan_hash: u64,
        fitness: f64,
        len: usize,
        accepted: bool,
        worst_before: Option<f64>,
        reason: Option<&'static str>,
    },
    /// An island was reported lost: its migrants are no longer waited for.
    IslandLost(u32),
    /// A generation completed.
    Progress {
        generation: u64,
        evaluations: u64,
        best_fitness: f64,
        reached: bool,
    },
}

/// One island of a run.
#[derive(Debug)]
pub struct IslandNode {
    spec: IslandSpec,
    id: u32,
    island: Island,
    dispatch: Dispatch,
    arrivals: Arrivals,
    phase: Phase,
    stop_at: Option<u64>,
    stop_now: bool,
    /// (fitness bits, plan hash) of the best plan last sent.
    last_best: Option<(u64, u64)>,
    /// Islands this one sends migrants to (those reported lost removed).
    destinations: BTreeSet<u32>,
    accepted: u64,
    refused: u64,
    /// Modules simulated for this island's accepted results; of those, the modules the
    /// workers applied, and the plans that resumed from kept states.
    modules: u64,
    applied: u64,
    resumed: u64,
    /// Which worker simulated each current member (by plan hash): its children go there.
    simulated_by: HashMap<u64, u32>,
    /// The plans of the batch being evaluated (index = position in the dispatch).
    batch: Vec<Plan>,
    /// The time of the latest tick.
    now: Duration,
}

impl IslandNode {
    /// Island `spec`'s node, fresh (random plans, warm-started) or from `saved`, a state saved
    /// between generations (it breeds its next generation first, as it would have). Its first
    /// batch is ready to assign; a resumed node's first actions tell its best plan so far.
    pub fn new(spec: IslandSpec, id: u32, saved: Option<Island>) -> Result<IslandNode, GaError> {
        let layout = &spec.layout;
        let island = match saved {
            Some(mut island) => {
                island.breed();
                island
            }
            None => spec.search.fresh_island(id)?,
        };
        let topology = &spec.search.migration.topology;
        let destinations = topology
            .neighbours(id, layout.islands)
            .into_iter()
            .collect();
        let senders: Vec<u32> = (0..layout.islands)
            .filter(|&f| topology.neighbours(f, layout.islands).contains(&id))
            .collect();
        let mut node = IslandNode {
            dispatch: Dispatch::new(
                layout.workers,
                spec.max_tries,
                Duration::from_millis(spec.worker_deadline_ms),
            ),
            arrivals: Arrivals::new(spec.plan_rules(), senders),
            id,
            modules: island.modules(),
            island,
            spec,
            phase: Phase::Evaluating,
            stop_at: None,
            stop_now: false,
            last_best: None,
            destinations,
            accepted: 0,
            refused: 0,
            applied: 0,
            resumed: 0,
            simulated_by: HashMap::new(),
            batch: Vec::new(),
            now: Duration::ZERO,
        };
        node.batch = node.island.batch();
        let g0 = node.island.generation();
        node.dispatch.start(g0, &node.batch);
        Ok(node)
    }

    /// Actions to take before the first event: a resumed node tells the coordinator its best
    /// plan so far (the coordinator's record of bests starts now).
    pub fn start(&mut self) -> Vec<Action> {
        let mut out = Vec::new();
        let g = self.island.generation();
        if g > 0 {
            self.best(g, &mut out);
        }
        out
    }

    pub fn id(&self) -> u32 {
        self.id
    }

    pub fn island(&self) -> &Island {
        &self.island
    }

    /// The island, once the node is done with.
    pub fn into_island(self) -> Island {
        self.island
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// Destinations of this island's migrants.
    pub fn destinations(&self) -> &BTreeSet<u32> {
        &self.destinations
    }

    /// Plan `index` of `generation`'s batch, while that batch is the current one.
    pub fn batch_plan(&self, generation: u64, index: u32) -> Option<&Plan> {
        if generation != self.dispatch.generation() {
            return None;
        }
        self.batch.get(index as usize)
    }

    /// The header of a request to evaluate plan `a.index` of `generation`'s batch (length and
    /// hash are set by the send).
    pub fn work_header(&self, generation: u64, a: &Assignment) -> PlanHeader {
        PlanHeader {
            index: a.index,
            attempt: a.attempt,
            ..PlanHeader::new(
                MessageKind::Evaluate,
                self.spec.layout.run_id,
                self.id,
                generation,
                0.0,
                0,
                &[],
            )
        }
    }

    /// Handles one event and says what to do.
    pub fn on(&mut self, event: Event<'_>) -> Result<Vec<Action>, GaError> {
        let mut out = Vec::new();
        match event {
            Event::Result {
                generation,
                index,
                attempt,
                worker,
                eval,
                applied,
                resumed,
            } => self.result(generation, index, attempt, worker, eval, applied, resumed),
            Event::Migrant {
                header,
                genes,
                simulate,
            } => self.migrant(header, genes, simulate, &mut out),
            Event::Control {
                kind,
                target,
                value,
            } => self.control(kind, target, value, &mut out),
            Event::Undelivered { assignment, why } => {
                // Taken for hung: the plan waits for a ready worker.
                self.dispatch.undelivered(assignment, self.now);
                out.push(Action::Note(Note::Undelivered {
                    worker: assignment.worker,
                    why,
                }));
            }
            Event::Tick { now } => {
                self.now = now;
                for w in self.dispatch.check_deadlines(now) {
                    out.push(Action::Note(Note::WorkerHung(w)));
                }
                self.advance(now, &mut out)?;
            }
        }
        Ok(out)
    }

    /// A report of `kind` as of generation `g`, from the island's state (the transport adds
    /// its counters of migrants sent and messages undelivered).
    pub fn report(&self, kind: ReportKind, g: u64) -> Report {
        let best = self.island.best();
        Report {
            version: PROTOCOL_VERSION,
            kind: kind as u16,
            from: self.id,
            run: self.spec.layout.run_id,
            generation: g,
            evaluations: self.island.evaluations(),
            simulations: self.island.simulations(),
            modules: self.modules,
            best_fitness: best.map_or(f64::NEG_INFINITY, |b| b.eval.fitness),
            reached: u8::from(best.is_some_and(|b| b.eval.reached)),
            stall: self.island.stall(),
            migrants_sent: 0,
            migrants_accepted: self.accepted,
            migrants_refused: self.refused,
            undelivered: 0,
            late_results: self.dispatch.late(),
            retried: self.dispatch.retried(),
            quarantined: self.dispatch.quarantined(),
            restarts: self.island.restarts(),
            reserved: [0; 7],
            applied: self.applied,
            resumed: self.resumed,
            store_bytes: 0,
        }
    }

    /// The best plan was sent but did not arrive: it is sent again with the next report.
    pub fn best_undelivered(&mut self) {
        self.last_best = None;
    }

    #[allow(clippy::too_many_arguments)]
    fn result(
        &mut self,
        generation: u64,
        index: u32,
        attempt: u32,
        worker: u32,
        eval: Evaluation,
        applied: u32,
        resumed: bool,
    ) {
        let cost = eval.modules_simulated();
        let verdict = self
            .dispatch
            .accept(generation, index, attempt, worker, eval, self.now);
        if verdict == Verdict::Accepted {
            self.modules += cost;
            self.applied += u64::from(applied);
            self.resumed += u64::from(resumed);
            if let Some(plan) = self.batch.get(index as usize) {
                self.simulated_by.insert(plan_hash_ids(plan), worker);
            }
        }
    }

    fn migrant(
        &mut self,
        header: &PlanHeader,
        genes: &[u16],
        simulate: &mut dyn FnMut(&[ModuleId]) -> Evaluation,
        out: &mut Vec<Action>,
    ) {
        match self.arrivals.offer(header, genes, simulate) {
            Ok(()) => out.push(Action::Note(Note::Arrived(*header))),
            Err(why) => {
                self.refused += 1;
                out.push(Action::Note(Note::Refused {
                    header: *header,
                    plan_hash: selfplan_proto::plan_hash(genes),
                    len: genes.len(),
                    why,
                }));
            }
        }
    }

    fn control(&mut self, kind: ControlKind, target: u32, value: u64, out: &mut Vec<Action>) {
        match kind {
            ControlKind::Shutdown => {}
            ControlKind::StopAt => {
                self.stop_at = Some(self.stop_at.map_or(value, |s| s.min(value)));
            }
            ControlKind::StopNow => self.stop_now = true,
            ControlKind::WorkerLost => {
                let n = self.dispatch.worker_lost(target, value != 0);
                out.push(Action::Note(Note::WorkerLost {
                    worker: target,
                    taken_back: n,
                }));
            }
            ControlKind::WorkerUp => self.dispatch.worker_up(target, self.now),
            ControlKind::IslandLost => {
                self.arrivals.sender_lost(target);
                self.destinations.remove(&target);
                out.push(Action::Note(Note::IslandLost(target)));
            }
        }
    }

    /// Whether the run has told this island to stop by generation `g`.
    fn told(&self, g: u64) -> bool {
        self.stop_now || self.stop_at.is_some_and(|s| g >= s)
    }

    /// Advances as far as the results and migrants in hand let it: sends, completes
    /// generations, passes barriers, stops.
    fn advance(&mut self, now: Duration, out: &mut Vec<Action>) -> Result<(), GaError> {
        loop {
            let g = self.island.generation();
            if self.phase == Phase::Evaluating && self.told(g) {
                // The batch under way is past the end of the run: drop it.
                self.finish(out);
            }
            match self.phase {
                Phase::Finished => return Ok(()),
                Phase::Evaluating => {
                    let generation = self.dispatch.generation();
                    for assignment in self.dispatch.assign(now) {
                        out.push(Action::Evaluate {
                            generation,
                            assignment,
                        });
                    }
                    let Some(results) = self.dispatch.take_results() else {
                        return Ok(());
                    };
                    self.island.complete(results)?;
                    let g = self.island.generation();
                    if self.spec.layout.islands > 1 && self.spec.search.migration.due(g) {
                        self.emigrate(g, out);
                        self.phase = Phase::Barrier(g);
                    } else {
                        self.after_generation(g, out);
                    }
                }
                Phase::Barrier(g) => {
                    let migrants = if self.spec.deterministic {
                        if self.stop_at.is_some_and(|s| s < g) || self.stop_now {
                            // The run ended before this barrier: nobody sends its migrants.
                            self.finish(out);
                            continue;
                        }
                        if !self.arrivals.missing(g).is_empty() {
                            return Ok(());
                        }
                        self.arrivals.take(g)
                    } else {
                        self.arrivals.take_up_to(g)
                    };
                    self.immigrate(g, migrants, out);
                    self.after_generation(g, out);
                }
            }
        }
    }

    fn finish(&mut self, out: &mut Vec<Action>) {
        let g = self.island.generation();
        out.push(Action::Report(self.report(ReportKind::Finished, g)));
        self.phase = Phase::Finished;
    }

    fn emigrate(&mut self, g: u64, out: &mut Vec<Action>) {
        let migrants: Vec<Member> = self.island.emigrants(self.spec.search.migration.count);
        let of = u16::try_from(migrants.len()).unwrap_or(u16::MAX);
        let run = self.spec.layout.run_id;
        for &to in &self.destinations {
            for (rank, m) in migrants.iter().enumerate() {
                let genes: Vec<u16> = m.plan.iter().map(|x| x.get()).collect();
                let mut header =
                    PlanHeader::new(MessageKind::Migrant, run, self.id, g, 0.0, 0, &genes);
                header.set_evaluation(&m.eval);
                header.to = to;
                header.rank = u16::try_from(rank).unwrap_or(u16::MAX);
                header.of = of;
                out.push(Action::Migrate { header, genes });
            }
        }
    }

    fn immigrate(&mut self, g: u64, migrants: Vec<(u32, Member)>, out: &mut Vec<Action>) {
        for (order, (from, m)) in migrants.into_iter().enumerate() {
            let plan_hash = plan_hash_ids(&m.plan);
            let len = m.plan.len();
            let fitness = m.eval.fitness;
            let worst_before = self.island.worst_fitness();
            let quarantined = self.island.in_restart_quarantine();
            let accepted = self.island.immigrate(m);
            if accepted {
                self.accepted += 1;
            }
            let reason = match (accepted, quarantined) {
                (true, _) => None,
                (false, true) => Some("restart_quarantine"),
                (false, false) => Some("not_better"),
            };
            out.push(Action::Note(Note::Received {
                from,
                generation: g,
                order,
                plan_hash,
                fitness,
                len,
                accepted,
                worst_before,
                reason,
            }));
        }
    }

    /// Generation `g` is over (its barrier passed): report, stop or save, breed the next.
    fn after_generation(&mut self, g: u64, out: &mut Vec<Action>) {
        self.best(g, out);
        out.push(Action::Report(self.report(ReportKind::Progress, g)));
        let best = self.island.best();
        out.push(Action::Note(Note::Progress {
            generation: g,
            evaluations: self.island.evaluations(),
            best_fitness: best.map_or(f64::NEG_INFINITY, |b| b.eval.fitness),
            reached: best.is_some_and(|b| b.eval.reached),
        }));
        let max_gen = self.spec.search.stop.max_generations;
        if self.told(g) || max_gen.is_some_and(|m| g >= m) {
            self.finish(out);
            return;
        }
        if self
            .spec
            .checkpoint_every
            .is_some_and(|k| k > 0 && g.is_multiple_of(k))
        {
            out.push(Action::Save {
                generation: g,
                island: Box::new(self.island.clone()),
            });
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
    }

    /// The best plan, if it changed since it was last sent.
    fn best(&mut self, g: u64, out: &mut Vec<Action>) {
        let Some(best) = self.island.best() else {
            return;
        };
        let key = (best.eval.fitness.to_bits(), plan_hash_ids(&best.plan));
        if self.last_best == Some(key) {
            return;
        }
        self.last_best = Some(key);
        // Length and hash are set by the send.
        let mut header = PlanHeader::new(
            MessageKind::Best,
            self.spec.layout.run_id,
            self.id,
            g,
            0.0,
            0,
            &[],
        );
        header.set_evaluation(&best.eval);
        header.evaluations = self.island.evaluations();
        out.push(Action::Best {
            header,
            plan: best.plan.clone(),
        });
    }
}
