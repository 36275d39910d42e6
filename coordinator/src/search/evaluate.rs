//! In-process batch evaluation on a few threads: the batch is cut into contiguous chunks, each
//! thread simulates one, and results are put back in plan order, so the outcome does not depend
//! on the number of threads. The threads share one state store (incremental evaluation), so a
//! child resumes from its parent's states whichever thread simulated the parent.

use crate::run::outcome::IncrementalFigures;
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

/// `items.iter().map(f).collect()` on `threads` threads: each thread takes the next item not yet
/// taken (plans differ widely in cost, so fixed shares would leave a thread idle), and the
/// results are put back in item order (so they do not depend on `threads` or on timing). A
/// thread's panic is carried to the caller.
pub fn map_in_order<T: Sync, R: Send>(
    items: &[T],
    threads: usize,
    f: impl Fn(&T) -> R + Sync,
) -> Vec<R> {
    if threads <= 1 || items.len() < 2 {
        return items.iter().map(f).collect();
    }
    let next = std::sync::atomic::AtomicUsize::new(0);
    let (f, next) = (&f, &next);
    let taken = |_| {
        let mut out = Vec::new();
        loop {
            let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            let Some(item) = items.get(i) else {
                return out;
            };
            out.push((i, f(item)));
        }
    };
    let mut slots: Vec<Option<R>> = std::iter::repeat_with(|| None).take(items.len()).collect();
    std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads.min(items.len()))
            .map(|t| s.spawn(move || taken(t)))
            .collect();
        for h in handles {
            match h.join() {
                Ok(v) => {
                    for (i, r) in v {
                        slots[i] = Some(r);
                    }
                }
                // The simulator does not panic on any plan (it is tested so); should a thread
                // die anyway, its panic is carried to the caller.
                Err(e) => std::panic::resume_unwind(e),
            }
        }
    });
    slots
        .into_iter()
        .map(|r| r.expect("every index below the length is taken by exactly one thread"))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::map_in_order;

    #[test]
    fn map_in_order_keeps_item_order_whatever_the_threads() {
        // Uneven costs, so threads take items in an order that depends on timing.
        let items: Vec<u64> = (0..200).map(|i| (i * 7919) % 97).collect();
        let f = |&x: &u64| (0..x * 50).fold(x, |a, b| a.wrapping_mul(31).wrapping_add(b));
        let plain: Vec<u64> = items.iter().map(f).collect();
        for threads in [1, 2, 3, 8, 500] {
            assert_eq!(map_in_order(&items, threads, f), plain, "threads {threads}");
        }
        assert!(map_in_order(&[] as &[u64], 4, f).is_empty());
    }

    #[test]
    fn map_in_order_carries_a_thread_panic() {
        let items: Vec<u32> = (0..10).collect();
        let r = std::panic::catch_unwind(|| {
            map_in_order(&items, 2, |&x| {
                assert!(x != 7, "item seven");
                x
            })
        });
        assert!(r.is_err());
    }
}
