//! In-process batch evaluation on a few threads: the batch is cut into contiguous chunks, each
//! thread simulates one, and results are put back in plan order, so the outcome does not depend
//! on the number of threads.

use selfplan_island::BatchEvaluator;
use selfplan_proto::{Evaluation, Plan};
use selfplan_sim::Simulator;

/// Evaluates batches with `threads` threads sharing one simulator.
#[derive(Debug)]
pub struct ThreadedEvaluator<'a> {
    sim: &'a Simulator,
    threads: usize,
    /// Modules simulated (executed plus the one that stopped each plan).
    pub modules: u64,
}

impl<'a> ThreadedEvaluator<'a> {
    /// An evaluator on `threads` threads (at least one).
    pub fn new(sim: &'a Simulator, threads: usize) -> Self {
        ThreadedEvaluator {
            sim,
            threads: threads.max(1),
            modules: 0,
        }
    }
}

impl BatchEvaluator for ThreadedEvaluator<'_> {
    fn evaluate_batch(&mut self, plans: &[Plan]) -> Vec<Evaluation> {
        let sim = self.sim;
        let chunk = plans.len().div_ceil(self.threads).max(1);
        let results: Vec<Evaluation> = if self.threads == 1 || plans.len() < 2 {
            plans.iter().map(|p| sim.evaluate(p)).collect()
        } else {
            std::thread::scope(|s| {
                let handles: Vec<_> = plans
                    .chunks(chunk)
                    .map(|c| s.spawn(move || c.iter().map(|p| sim.evaluate(p)).collect::<Vec<_>>()))
                    .collect();
                handles
                    .into_iter()
                    .flat_map(|h| match h.join() {
                        Ok(v) => v,
                        // The simulator does not panic on any plan (it is tested so); should a
                        // thread die anyway, its panic is carried to the caller.
                        Err(e) => std::panic::resume_unwind(e),
                    })
                    .collect()
            })
        };
        self.modules += results
            .iter()
            .map(Evaluation::modules_simulated)
            .sum::<u64>();
        results
    }
}
