//! An in-process island-model search: N islands evolving in lockstep, their batches evaluated
//! together by a [`BatchEvaluator`], migrating at generation barriers. Deterministic for a seed
//! whatever the evaluator's parallelism, since results are matched to plans by position.

use crate::island::{GaError, GaParams, Island, Member, StopReason, StopRules};
use crate::migration::{Delivery, MigrationPolicy, migrate};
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
        let best = best_of(&islands);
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
        if let Some(r) = stop_reason(&islands, &spec.stop, evaluations) {
            break r;
        }
        for island in &mut islands {
            island.breed();
        }
    };
    let (best_island, best) = match best_of(&islands) {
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
pub fn best_of(islands: &[Island]) -> Option<(u32, &Member)> {
    islands
        .iter()
        .filter_map(|i| i.best().map(|m| (i.id(), m)))
        .reduce(|a, b| {
            if b.1.eval.fitness > a.1.eval.fitness {
                b
            } else {
                a
            }
        })
}

fn stop_reason(islands: &[Island], rules: &StopRules, evaluations: u64) -> Option<StopReason> {
    if rules.stop_on_goal
        && islands
            .iter()
            .any(|i| i.best().is_some_and(|b| b.eval.reached))
    {
        return Some(StopReason::Goal);
    }
    if rules.max_evaluations.is_some_and(|e| evaluations >= e) {
        return Some(StopReason::Evaluations);
    }
    if rules
        .max_generations
        .is_some_and(|g| islands[0].generation() >= g)
    {
        return Some(StopReason::Generations);
    }
    if rules
        .stall_generations
        .is_some_and(|s| islands.iter().all(|i| i.stall() >= s))
    {
        return Some(StopReason::Stall);
    }
    None
}
