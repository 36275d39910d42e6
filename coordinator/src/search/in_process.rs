//! The in-process search: every island in this process, in lockstep, their batches evaluated
//! together on a few threads ([`ThreadedEvaluator`]), saved at checkpoint generations.

use crate::formats::checkpoint::{Checkpoint, Saver};
use crate::run::error::SearchError;
use crate::run::outcome::Outcome;
use crate::run::view::RunView;
use crate::search::evaluate::ThreadedEvaluator;
use selfplan_island::{Control, Island, Saving, SearchSpec, Start, run_search_from};
use selfplan_sim::{IncrementalSpec, Simulator};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Every island in this process, batches evaluated on `threads` threads; saved by `saving.0`,
/// continuing the checkpoint `saving.1`.
#[allow(clippy::too_many_arguments)]
pub fn search_in_process(
    spec: &SearchSpec,
    sim: &Simulator,
    incremental: IncrementalSpec,
    threads: usize,
    saving: (Option<&Saver>, Option<&Checkpoint>),
    interrupted: &Arc<AtomicBool>,
    started: Instant,
    view: &mut dyn RunView,
) -> Result<Outcome, SearchError> {
    let (saver, from) = saving;
    let mut evaluator = ThreadedEvaluator::new(sim, threads, incremental);
    let history = std::cell::RefCell::new(from.map_or_else(Vec::new, |c| c.history.clone()));
    let first_success = std::cell::Cell::new(from.and_then(|c| c.first_success));
    let view = std::cell::RefCell::new(view);
    let mut first_generation = None;
    let mut save = |g: u64, islands: &[Island]| {
        if let Some(s) = saver
            && let Err(e) = s.save(
                g,
                islands,
                &history.borrow(),
                first_success.get(),
                started.elapsed().as_secs_f64(),
            )
        {
            view.borrow_mut().note(&e);
        }
    };
    let start = match from {
        Some(c) => Start::Saved(c.islands.clone()),
        None => Start::Fresh,
    };
    let result = run_search_from(
        spec,
        start,
        &mut evaluator,
        &mut |p| {
            first_generation.get_or_insert_with(Instant::now);
            history.borrow_mut().push(p.best_fitness);
            if p.reached && first_success.get().is_none() {
                first_success.set(Some((p.generation, p.evaluations)));
            }
            view.borrow_mut().lockstep(p);
            let elapsed = started.elapsed().as_secs_f64();
            match spec
                .stop
                .clock_reason(elapsed, interrupted.load(Ordering::SeqCst))
            {
                Some(reason) => Control::Stop(reason),
                None => Control::Continue,
            }
        },
        saver.map(|s| Saving {
            every: s.every,
            save: &mut save,
        }),
    )?;
    let decided = Some(Instant::now());
    let view = view.into_inner();
    view.finish();
    let history = history.into_inner();
    let first_success = first_success.get();
    let improvements = result
        .islands
        .iter()
        .flat_map(|i| {
            i.improvements()
                .iter()
                .map(move |m| (i.id(), m.generation, m.old.clone(), m.new.clone()))
        })
        .collect();
    Ok(Outcome {
        islands: spec.islands,
        history,
        improvements,
        first_success,
        best: result.best,
        best_island: result.best_island,
        reason: result.reason,
        generations: result.generations,
        evaluations: result.evaluations,
        simulations: result.simulations,
        modules: result.islands.iter().map(Island::modules).sum(),
        mode: "in-process".to_string(),
        workers: 0,
        run: None,
        faults: None,
        incremental: evaluator.figures(),
        first_generation,
        decided,
    })
}
