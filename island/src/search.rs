//! An in-process island-model search: N islands evolving in lockstep, their batches evaluated
//! together by a [`BatchEvaluator`], migrating at generation barriers. Deterministic for a seed
//! whatever the evaluator's parallelism, since results are matched to plans by position.

use crate::island::{Island, Member, best_of};
use crate::migration::Delivery;
use crate::node::{Action, Event, IslandNode, Note};
use crate::params::{GaError, StopReason, StopState};
use crate::spec::IslandSpec;
pub use crate::spec::SearchSpec;
use selfplan_proto::wire::{Report, ReportKind};
use selfplan_proto::{Evaluation, Layout, ModuleId, Plan, PlanHeader};
use std::time::Duration;

/// Evaluates batches of plans; the i-th result belongs to the i-th plan.
pub trait BatchEvaluator {
    fn evaluate_batch(&mut self, plans: &[Plan]) -> Vec<Evaluation>;
}

/// What the caller sees after each generation.
#[derive(Debug)]
pub struct Progress<'a> {
    pub islands: Vec<&'a Island>,
    pub generation: u64,
    pub evaluations: u64,
    pub simulations: u64,
    /// Fitness of the best plan of all islands.
    pub best_fitness: f64,
    pub reached: bool,
    /// Deliveries of the last migration, if one just happened.
    pub deliveries: &'a [Delivery],
}

/// The caller's verdict after a generation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Control {
    Continue,
    /// Stop for this reason (wall time, an interrupt ...).
    Stop(StopReason),
}

/// The outcome of a search.
#[derive(Debug)]
pub struct SearchResult {
    pub islands: Vec<Island>,
    pub best: Option<Member>,
    /// Island that holds `best`.
    pub best_island: Option<u32>,
    pub reason: StopReason,
    pub generations: u64,
    pub evaluations: u64,
    pub simulations: u64,
}

/// Where a search starts.
#[derive(Debug)]
pub enum Start {
    /// New islands (random plans, and the warm plans if any).
    Fresh,
    /// Islands saved between generations (a checkpoint): they breed their next generation
    /// first, as they would have had the run gone on.
    Saved(Vec<Island>),
}

/// Runs the search until a stopping rule holds or `control` says stop.
pub fn run_search(
    spec: &SearchSpec,
    evaluator: &mut dyn BatchEvaluator,
    control: &mut dyn FnMut(&Progress) -> Control,
) -> Result<SearchResult, GaError> {
    run_search_from(spec, Start::Fresh, evaluator, control, None)
}

/// Fresh islands of `spec`, warm-started.
pub fn fresh_islands(spec: &SearchSpec) -> Result<Vec<Island>, GaError> {
    (0..spec.islands.max(1))
        .map(|id| spec.fresh_island(id))
        .collect()
}

/// What a search saves: every `every` generations, `save(generation, islands)` sees the islands
/// after that generation (the stopping rules and `control` let the search go on from it),
/// before they breed: what a checkpoint keeps ([`Start::Saved`] continues from it exactly).
pub struct Saving<'a> {
    pub every: u64,
    pub save: &'a mut dyn FnMut(u64, &[Island]),
}

impl std::fmt::Debug for Saving<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Saving")
            .field("every", &self.every)
            .finish()
    }
}

/// The run id of the in-process search, in its nodes' messages.
const IN_PROCESS: &str = "in-process";

/// [`run_search`] from `start`, saving as `saving` says. The islands are [`IslandNode`]s, the
/// nodes the island processes run, driven in lockstep over an in-memory transport: every
/// node's plans of a generation are evaluated as one batch by `evaluator` (one virtual worker),
/// migrants go straight to their destination (simulated again there by `evaluator`, as an
/// island process does), and once every node has reported a generation the stop is decided
/// on their reports, as the coordinator's tracker decides it.
pub fn run_search_from(
    spec: &SearchSpec,
    start: Start,
    evaluator: &mut dyn BatchEvaluator,
    control: &mut dyn FnMut(&Progress) -> Control,
    mut saving: Option<Saving<'_>>,
) -> Result<SearchResult, GaError> {
    let n = spec.islands.max(1);
    let saved: Vec<Option<Island>> = match start {
        Start::Fresh => (0..n).map(|_| None).collect(),
        Start::Saved(islands) => {
            check_saved(spec, &islands)?;
            islands.into_iter().map(Some).collect()
        }
    };
    let node_spec = IslandSpec {
        layout: Layout {
            run: IN_PROCESS.into(),
            run_id: selfplan_proto::run_id(IN_PROCESS),
            islands: n,
            workers: 1,
            batch: u32::try_from(spec.ga.population).unwrap_or(u32::MAX),
            max_len: u32::try_from(spec.ga.max_length).unwrap_or(u32::MAX),
            migrants: u32::try_from(spec.migration.count).unwrap_or(u32::MAX),
        },
        search: spec.clone(),
        deterministic: true,
        worker_deadline_ms: u64::MAX,
        max_tries: 1,
        log_dir: None,
        parent: 0,
        checkpoint_every: saving.as_ref().map(|s| s.every),
        resume: false,
        state_dir: None,
    };
    let nodes = saved
        .into_iter()
        .zip(0..)
        .map(|(s, id)| IslandNode::new(node_spec.clone(), id, s))
        .collect::<Result<Vec<_>, _>>()?;
    let mut lockstep = Lockstep::new(nodes, evaluator);
    for i in 0..lockstep.nodes.len() {
        let actions = lockstep.nodes[i].start();
        lockstep.absorb(i, actions);
    }
    let mut generation = lockstep.nodes[0].island().generation();
    let reason = loop {
        generation += 1;
        lockstep.run_generation(generation)?;
        let islands: Vec<&Island> = lockstep.nodes.iter().map(IslandNode::island).collect();
        // Every node's report of this generation (a node finished before it: its last).
        let of_g = lockstep.reports_at.remove(&generation).unwrap_or_default();
        let reports: Vec<&Report> = (0..lockstep.nodes.len())
            .filter_map(|i| {
                of_g.get(i)
                    .and_then(Option::as_ref)
                    .or(lockstep.reports[i].as_ref())
            })
            .collect();
        lockstep.reports_at.retain(|&k, _| k > generation);
        let best = reports
            .iter()
            .map(|r| r.best_fitness)
            .fold(f64::NEG_INFINITY, f64::max);
        let deliveries = std::mem::take(&mut lockstep.deliveries);
        let progress = Progress {
            islands,
            generation,
            evaluations: reports.iter().map(|r| r.evaluations).sum(),
            simulations: reports.iter().map(|r| r.simulations).sum(),
            best_fitness: best,
            reached: reports.iter().any(|r| r.reached != 0),
            deliveries: &deliveries,
        };
        if let Control::Stop(r) = control(&progress) {
            break r;
        }
        let states: Vec<StopState> = reports
            .iter()
            .map(|r| StopState {
                evaluations: r.evaluations,
                reached: r.reached != 0,
                stall: r.stall,
            })
            .collect();
        if let Some(r) = spec.stop.reason(generation, &states) {
            break r;
        }
        if let Some(s) = &mut saving
            && let Some(islands) = lockstep.saves.remove(&generation)
        {
            let islands: Vec<Island> = islands.into_iter().flatten().collect();
            if islands.len() == lockstep.nodes.len() {
                (s.save)(generation, &islands);
            }
        }
        lockstep.saves.retain(|&g, _| g > generation);
    };
    let (best_island, best) = match best_island_of(lockstep.nodes.iter().map(IslandNode::island)) {
        Some((i, m)) => (Some(i), Some(m.clone())),
        None => (None, None),
    };
    let reports: Vec<&Report> = lockstep.reports.iter().flatten().collect();
    Ok(SearchResult {
        generations: generation,
        evaluations: reports.iter().map(|r| r.evaluations).sum(),
        simulations: reports.iter().map(|r| r.simulations).sum(),
        islands: lockstep
            .nodes
            .into_iter()
            .map(IslandNode::into_island)
            .collect(),
        best,
        best_island,
        reason,
    })
}

/// The nodes of an in-process search and what travels between them.
struct Lockstep<'a> {
    nodes: Vec<IslandNode>,
    evaluator: &'a mut dyn BatchEvaluator,
    /// Plans to evaluate: (node, generation, assignment).
    evaluate: Vec<(usize, u64, crate::Assignment)>,
    /// Migrants on their way.
    migrants: std::collections::VecDeque<(PlanHeader, Vec<u16>)>,
    /// Each node's latest progress report.
    reports: Vec<Option<Report>>,
    /// Each generation's progress reports, by node: a node whose batch needs no evaluation
    /// (every plan known) completes a generation and reports it without waiting, so it may
    /// report two in one round.
    reports_at: std::collections::BTreeMap<u64, Vec<Option<Report>>>,
    finished: Vec<bool>,
    /// Each generation's saved islands, by node.
    saves: std::collections::BTreeMap<u64, Vec<Option<Island>>>,
    deliveries: Vec<Delivery>,
}

impl<'a> Lockstep<'a> {
    fn new(nodes: Vec<IslandNode>, evaluator: &'a mut dyn BatchEvaluator) -> Lockstep<'a> {
        let n = nodes.len();
        Lockstep {
            nodes,
            evaluator,
            evaluate: Vec::new(),
            migrants: std::collections::VecDeque::new(),
            reports: vec![None; n],
            reports_at: std::collections::BTreeMap::new(),
            finished: vec![false; n],
            saves: std::collections::BTreeMap::new(),
            deliveries: Vec::new(),
        }
    }

    /// Takes node `i`'s actions: what to evaluate, migrants, reports, saved states.
    fn absorb(&mut self, i: usize, actions: Vec<Action>) {
        for a in actions {
            match a {
                Action::Evaluate {
                    generation,
                    assignment,
                } => self.evaluate.push((i, generation, assignment)),
                Action::Migrate { header, genes } => self.migrants.push_back((header, genes)),
                Action::Report(r) if r.kind == ReportKind::Progress as u16 => {
                    self.reports[i] = Some(r);
                    let n = self.nodes.len();
                    self.reports_at
                        .entry(r.generation)
                        .or_insert_with(|| vec![None; n])[i] = Some(r);
                }
                Action::Report(r) if r.kind == ReportKind::Finished as u16 => {
                    self.finished[i] = true;
                }
                Action::Save { generation, island } => {
                    let n = self.nodes.len();
                    self.saves
                        .entry(generation)
                        .or_insert_with(|| vec![None; n])[i] = Some(*island);
                }
                Action::Note(Note::Received {
                    from,
                    generation,
                    plan_hash,
                    fitness,
                    accepted,
                    reason,
                    ..
                }) => self.deliveries.push(Delivery {
                    from,
                    to: self.nodes[i].id(),
                    generation,
                    fitness,
                    plan_hash,
                    accepted,
                    reason: reason.map(str::to_string),
                }),
                Action::Note(Note::Refused { header, why, .. }) => {
                    self.deliveries.push(Delivery {
                        from: header.island,
                        to: self.nodes[i].id(),
                        generation: header.generation,
                        fitness: header.fitness,
                        plan_hash: header.plan_hash,
                        accepted: false,
                        reason: Some(why.name().to_string()),
                    });
                }
                Action::Report(_) | Action::Best { .. } | Action::Note(_) => {}
            }
        }
    }

    /// Whether every node has reported `g` (or finished).
    fn reported(&self, g: u64) -> bool {
        let of_g = self.reports_at.get(&g);
        self.finished
            .iter()
            .enumerate()
            .all(|(i, &f)| f || of_g.is_some_and(|v| v[i].is_some()))
    }

    /// Runs the nodes until every one has reported generation `g`.
    fn run_generation(&mut self, g: u64) -> Result<(), GaError> {
        while !self.reported(g) {
            let mut moved = false;
            while let Some((header, genes)) = self.migrants.pop_front() {
                moved = true;
                let Some(to) = self.nodes.iter().position(|n| n.id() == header.to) else {
                    continue;
                };
                let evaluator = &mut *self.evaluator;
                let simulate = &mut |plan: &[ModuleId]| {
                    evaluator
                        .evaluate_batch(&[plan.to_vec()])
                        .pop()
                        .unwrap_or_else(crate::quarantine_evaluation)
                };
                let actions = self.nodes[to].on(Event::Migrant {
                    header: &header,
                    genes: &genes,
                    simulate,
                })?;
                self.absorb(to, actions);
            }
            // A node that has reported `g` waits for the others: its next batch is held back,
            // so no node runs ahead of the lockstep generation (the stop is decided on every
            // node's report of `g`, and heard at `g`). A node's course depends only on its own
            // stream and the migrants of its barriers, so holding it back changes nothing of it.
            let (todo, held): (Vec<_>, Vec<_>) = std::mem::take(&mut self.evaluate)
                .into_iter()
                .partition(|&(i, _, _)| self.reports[i].is_none_or(|r| r.generation < g));
            self.evaluate = held;
            if !todo.is_empty() {
                moved = true;
                let plans: Vec<Plan> = todo
                    .iter()
                    .map(|&(i, g, a)| {
                        self.nodes[i]
                            .batch_plan(g, a.index)
                            .cloned()
                            .unwrap_or_default()
                    })
                    .collect();
                let results = self.evaluator.evaluate_batch(&plans);
                if results.len() != plans.len() {
                    return Err(GaError::BatchSize {
                        expected: plans.len(),
                        got: results.len(),
                    });
                }
                for ((i, generation, a), eval) in todo.into_iter().zip(results) {
                    let actions = self.nodes[i].on(Event::Result {
                        generation,
                        index: a.index,
                        attempt: a.attempt,
                        worker: a.worker,
                        eval,
                        applied: 0,
                        resumed: false,
                    })?;
                    self.absorb(i, actions);
                }
            }
            let before = (self.evaluate.len(), self.migrants.len());
            for i in 0..self.nodes.len() {
                let actions = self.nodes[i].on(Event::Tick {
                    now: Duration::ZERO,
                })?;
                self.absorb(i, actions);
            }
            let after = (self.evaluate.len(), self.migrants.len());
            if !moved && before == after && !self.reported(g) {
                let at: Vec<String> = self
                    .reports
                    .iter()
                    .zip(&self.finished)
                    .map(|(r, f)| match (r, f) {
                        (_, true) => "finished".to_string(),
                        (Some(r), false) => r.generation.to_string(),
                        (None, false) => "-".to_string(),
                    })
                    .collect();
                return Err(GaError::Stalled(format!(
                    "the in-process search can go no further at generation {g} (the islands' last reports: {}; {} batch(es) held, {} migrant(s) on their way)",
                    at.join(", "),
                    self.evaluate.len(),
                    self.migrants.len()
                )));
            }
        }
        Ok(())
    }
}
/// Saved islands must be this search's: one per island in order, at one generation past the
/// first, with its settings and genes.
fn check_saved(spec: &SearchSpec, islands: &[Island]) -> Result<(), GaError> {
    let bad = |why: String| Err(GaError::Saved(why));
    if islands.len() != spec.islands.max(1) as usize {
        return bad(format!(
            "{} islands, the search has {}",
            islands.len(),
            spec.islands
        ));
    }
    let g = islands[0].generation();
    for (k, i) in islands.iter().enumerate() {
        if i.id() as usize != k {
            return bad(format!("island {} in place {k}", i.id()));
        }
        if i.generation() != g || g == 0 {
            return bad(format!(
                "island {k} at generation {}, island 0 at {g}",
                i.generation()
            ));
        }
        if *i.params() != spec.ga || i.genes() != spec.genes.as_slice() {
            return bad(format!("island {k} has other GA settings or genes"));
        }
    }
    Ok(())
}

/// The best member over all islands; ties go to the lowest island id.
pub fn best_island(islands: &[Island]) -> Option<(u32, &Member)> {
    best_island_of(islands.iter())
}

/// [`best_island`] over any sequence of islands.
pub fn best_island_of<'a>(islands: impl Iterator<Item = &'a Island>) -> Option<(u32, &'a Member)> {
    best_of(islands.filter_map(|i| i.best().map(|m| (i.id(), m))))
}
