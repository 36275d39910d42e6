//! The in-process search in lockstep: the caller hears every generation, in order, and a stop
//! it asks for at generation `g` ends the search there, even when islands complete generations
//! without evaluating anything (every plan of their batch already known), two in one round.
//! (Such an island may run ahead through those free generations, as an island process does;
//! what it needs evaluated waits for the lockstep generation.)

use selfplan_island::{
    BatchEvaluator, Control, GaParams, MigrationPolicy, SearchSpec, StopReason, StopRules,
    Topology, run_search,
};
use selfplan_proto::{Evaluation, ModuleId, Plan};

/// A plan that starts with module 1 is at the goal where it starts (nothing executed), so a
/// child's evaluation follows from such a parent's; any other runs out of modules, and its
/// children need evaluating. Some batches need none, others some.
struct Flat {
    evaluated: usize,
}

impl BatchEvaluator for Flat {
    fn evaluate_batch(&mut self, plans: &[Plan]) -> Vec<Evaluation> {
        self.evaluated += plans.len();
        plans
            .iter()
            .map(|p| Evaluation {
                fitness: p.len() as f64,
                executed: 0,
                reached: p.first() == Some(&ModuleId(1)),
                energy: 0.0,
                distance: 1.0,
                stop: None,
            })
            .collect()
    }
}

fn spec(islands: u32) -> SearchSpec {
    SearchSpec {
        seed: 5,
        islands,
        ga: GaParams {
            population: 8,
            init_min_length: 1,
            init_max_length: 3,
            max_length: 3,
            ..GaParams::default()
        },
        stop: StopRules {
            max_generations: Some(400),
            stop_on_goal: false,
            ..StopRules::default()
        },
        migration: MigrationPolicy {
            topology: Topology::Ring,
            interval: 7,
            count: 1,
        },
        genes: vec![ModuleId(1), ModuleId(2)],
        warm: Vec::new(),
        strategies: Vec::new(),
    }
}

#[test]
fn a_stop_asked_at_a_generation_ends_the_search_there_when_batches_need_no_evaluation() {
    for islands in [1, 3] {
        let mut seen = Vec::new();
        let mut ev = Flat { evaluated: 0 };
        let r = run_search(&spec(islands), &mut ev, &mut |p| {
            seen.push(p.generation);
            if p.generation >= 30 {
                Control::Stop(StopReason::Interrupted)
            } else {
                Control::Continue
            }
        })
        .expect("the search runs");
        assert_eq!(seen, (1..=30).collect::<Vec<u64>>(), "{islands} island(s)");
        assert_eq!(r.generations, 30);
        assert_eq!(r.reason, StopReason::Interrupted);
        // Nothing was evaluated past generation 30 (a batch of 8, a migrant, per island).
        let most = 31 * (8 + 2) * islands as usize;
        assert!(
            ev.evaluated <= most,
            "{} plans evaluated by a search stopped at 30 ({most} at most)",
            ev.evaluated
        );
    }
}
