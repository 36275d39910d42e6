//! In-process batch evaluation on a few threads: the batch is cut into contiguous chunks, each
//! thread simulates one, and results are put back in plan order, so the outcome does not depend
//! on the number of threads. The threads share one state store (incremental evaluation), so a
//! child resumes from its parent's states whichever thread simulated the parent.

use crate::planfile::IncrementalFigures;
use selfplan_island::BatchEvaluator;
use selfplan_proto::{Evaluation, Plan};
use selfplan_sim::{Evaluator, IncrementalSpec, Simulator};

/// Evaluates batches with `threads` threads sharing one simulator and one state store.
#[derive(Debug)]
pub struct ThreadedEvaluator<'a> {
    sim: &'a Simulator,
    threads: usize,
    spec: IncrementalSpec,
    evaluator: Evaluator,
    /// Modules simulated (executed plus the one that stopped each plan), as if from the start.
    pub modules: u64,
    /// Resumed results that differed from a simulation from the start (`check` only).
    pub mismatches: Vec<selfplan_sim::Mismatch>,
}

impl<'a> ThreadedEvaluator<'a> {
    /// An evaluator on `threads` threads (at least one).
    pub fn new(sim: &'a Simulator, threads: usize, spec: IncrementalSpec) -> Self {
        ThreadedEvaluator {
            sim,
            threads: threads.max(1),
            spec,
            evaluator: Evaluator::new(spec),
            modules: 0,
            mismatches: Vec::new(),
        }
    }

    /// What incremental evaluation did so far.
    pub fn figures(&self) -> IncrementalFigures {
        let st = self.evaluator.stats();
        IncrementalFigures {
            enabled: self.spec.enabled,
            modules_applied: st.modules_applied,
            plans_resumed: st.resumed,
            store_bytes_max: st.bytes,
            store_bound: if self.spec.enabled { st.bound } else { 0 },
        }
    }
}

impl BatchEvaluator for ThreadedEvaluator<'_> {
    fn evaluate_batch(&mut self, plans: &[Plan]) -> Vec<Evaluation> {
        let (sim, ev) = (self.sim, &self.evaluator);
        let one = |p: &Plan| ev.evaluate(sim, p);
        let results = map_in_order(plans, self.threads, one);
        let mut out = Vec::with_capacity(results.len());
        for (kept, mismatch) in results {
            self.modules += kept.evaluation.modules_simulated();
            self.mismatches.extend(mismatch);
            out.push(kept.evaluation);
        }
        out
    }
}

/// `items.iter().map(f).collect()` on `threads` threads: the items cut into contiguous chunks,
/// one thread each, the results put back in item order (so they do not depend on `threads`).
/// A thread's panic is carried to the caller.
pub fn map_in_order<T: Sync, R: Send>(
    items: &[T],
    threads: usize,
    f: impl Fn(&T) -> R + Sync,
) -> Vec<R> {
    if threads <= 1 || items.len() < 2 {
        return items.iter().map(f).collect();
    }
    let chunk = items.len().div_ceil(threads).max(1);
    let f = &f;
    std::thread::scope(|s| {
        let handles: Vec<_> = items
            .chunks(chunk)
            .map(|c| s.spawn(move || c.iter().map(f).collect::<Vec<_>>()))
            .collect();
        handles
            .into_iter()
            .flat_map(|h| match h.join() {
                Ok(v) => v,
                // The simulator does not panic on any plan (it is tested so); should a thread
                // die anyway, its panic is carried to the caller.
                Err(e) => std::panic::resume_unwind(e),
            })
            .collect()
    })
}
