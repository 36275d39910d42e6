//! An in-process island-model search: N islands evolving in lockstep, their batches evaluated
//! together by a [`BatchEvaluator`], migrating at generation barriers. Deterministic for a seed
//! whatever the evaluator's parallelism, since results are matched to plans by position.

use crate::island::{Island, Member, best_of};
use crate::migration::{Delivery, MigrationPolicy, migrate};
use crate::params::{GaError, GaParams, StopReason, StopRules, StopState};
use selfplan_proto::{Evaluation, ModuleId, Plan};

/// Evaluates batches of plans; the i-th result belongs to the i-th plan.
pub trait BatchEvaluator {
    fn evaluate_batch(&mut self, plans: &[Plan]) -> Vec<Evaluation>;
}

/// What the caller sees after each generation.
#[derive(Debug)]
pub struct Progress<'a> {
    pub islands: &'a [Island],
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

/// Settings of a search.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SearchSpec {
    pub seed: u64,
    pub islands: u32,
    pub ga: GaParams,
    pub stop: StopRules,
    pub migration: MigrationPolicy,
    pub genes: Vec<ModuleId>,
}

/// Runs the search until a stopping rule holds or `control` says stop.
pub fn run_search(
    spec: &SearchSpec,
    evaluator: &mut dyn BatchEvaluator,
    control: &mut dyn FnMut(&Progress) -> Control,
) -> Result<SearchResult, GaError> {
    let mut islands = (0..spec.islands.max(1))
        .map(|id| Island::new(id, spec.seed, spec.ga, spec.genes.clone()))
        .collect::<Result<Vec<_>, _>>()?;
    let reason = loop {
        // One generation of every island, evaluated as one batch.
        let mut sizes = Vec::with_capacity(islands.len());
        let mut all: Vec<Plan> = Vec::new();
        for island in &islands {
            let batch = island.batch();
            sizes.push(batch.len());
            all.extend(batch);
        }
        let mut results = evaluator.evaluate_batch(&all).into_iter();
        for (island, size) in islands.iter_mut().zip(sizes) {
            let mine: Vec<Evaluation> = results.by_ref().take(size).collect();
            island.complete(mine)?;
        }
        let generation = islands[0].generation();
        let deliveries = if islands.len() > 1 && spec.migration.due(generation) {
            migrate(&mut islands, &spec.migration)
        } else {
            Vec::new()
        };
        let evaluations: u64 = islands.iter().map(Island::evaluations).sum();
        let simulations: u64 = islands.iter().map(Island::simulations).sum();
        let best = best_island(&islands);
        let progress = Progress {
            islands: &islands,
            generation,
            evaluations,
            simulations,
            best_fitness: best.map_or(f64::NEG_INFINITY, |(_, m)| m.eval.fitness),
            reached: best.is_some_and(|(_, m)| m.eval.reached),
            deliveries: &deliveries,
        };
        if let Control::Stop(r) = control(&progress) {
            break r;
        }
        if let Some(r) = stop_reason(&islands, &spec.stop) {
            break r;
        }
        for island in &mut islands {
            island.breed();
        }
    };
    let (best_island, best) = match best_island(&islands) {
        Some((i, m)) => (Some(i), Some(m.clone())),
        None => (None, None),
    };
    Ok(SearchResult {
        generations: islands[0].generation(),
        evaluations: islands.iter().map(Island::evaluations).sum(),
        simulations: islands.iter().map(Island::simulations).sum(),
        islands,
        best,
        best_island,
        reason,
    })
}

/// The best member over all islands; ties go to the lowest island id.
pub fn best_island(islands: &[Island]) -> Option<(u32, &Member)> {
    best_of(islands.iter().filter_map(|i| i.best().map(|m| (i.id(), m))))
}

fn stop_reason(islands: &[Island], rules: &StopRules) -> Option<StopReason> {
    let states: Vec<StopState> = islands
        .iter()
        .map(|i| StopState {
            evaluations: i.evaluations(),
            reached: i.best().is_some_and(|b| b.eval.reached),
            stall: i.stall(),
        })
        .collect();
    rules.reason(islands[0].generation(), &states)
}
