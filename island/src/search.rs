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
    /// Plans that seed every island's first population beside random ones, with mutants of
    /// them ([`Island::warm_start`]): the old plan's remaining modules when re-planning.
    pub warm: Vec<selfplan_proto::Plan>,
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
    run_search_from(spec, Start::Fresh, evaluator, control, &mut |_, _| {})
}

/// Fresh islands of `spec`, warm-started.
pub fn fresh_islands(spec: &SearchSpec) -> Result<Vec<Island>, GaError> {
    (0..spec.islands.max(1))
        .map(|id| {
            let mut island = Island::new(id, spec.seed, spec.ga, spec.genes.clone())?;
            island.warm_start(spec.seed, &spec.warm);
            Ok(island)
        })
        .collect()
}

/// [`run_search`] from `start`; `saved(generation, islands)` sees the islands after every
/// generation that the stopping rules and `control` let the search go on from, before they
/// breed: what a checkpoint keeps ([`Start::Saved`] continues from it exactly).
pub fn run_search_from(
    spec: &SearchSpec,
    start: Start,
    evaluator: &mut dyn BatchEvaluator,
    control: &mut dyn FnMut(&Progress) -> Control,
    saved: &mut dyn FnMut(u64, &[Island]),
) -> Result<SearchResult, GaError> {
    let (mut islands, mut breed_first) = match start {
        Start::Fresh => (fresh_islands(spec)?, false),
        Start::Saved(islands) => {
            check_saved(spec, &islands)?;
            (islands, true)
        }
    };
    let reason = loop {
        if breed_first {
            for island in &mut islands {
                island.breed();
            }
        }
        breed_first = true;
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
        saved(generation, &islands);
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
