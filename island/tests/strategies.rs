//! The islands' strategies: climbers take a child only when it is at least as fit and start
//! again after their stall; the memetic GA breeds a quarter of its generation from its elite;
//! the gait search starts from crawl gaits; every strategy gives the same bits for the same seed.

use selfplan_island::{GaParams, Island, Strategy};
use selfplan_proto::{Evaluation, ModuleId};

fn genes() -> Vec<ModuleId> {
    [
        1, 2, 5, 6, 101, 105, 110, 201, 205, 210, 301, 305, 310, 401, 405, 410,
    ]
    .map(ModuleId)
    .to_vec()
}

fn eval(fitness: f64, executed: u32) -> Evaluation {
    Evaluation {
        fitness,
        executed,
        reached: false,
        energy: 0.0,
        distance: 1.0,
        stop: None,
    }
}

fn params() -> GaParams {
    GaParams {
        population: 6,
        elitism: 1,
        climb_restart_after: 3,
        ..GaParams::default()
    }
}

/// Completes a generation giving plan `i` of the batch `score(i, plan)`.
fn complete(island: &mut Island, score: &dyn Fn(usize, &[ModuleId]) -> f64) {
    let batch = island.batch();
    let evals = batch
        .iter()
        .enumerate()
        .map(|(i, p)| eval(score(i, p), p.len() as u32))
        .collect();
    island.complete(evals).expect("a whole batch");
}

#[test]
fn a_climber_keeps_its_plan_against_a_worse_child_and_takes_an_equal_one() {
    let mut island = Island::new_with(0, 1, params(), genes(), Strategy::Rmhc).expect("island");
    complete(&mut island, &|i, _| i as f64);
    let first: Vec<_> = island.members().iter().map(|m| m.plan.clone()).collect();
    island.breed();
    let children = island.batch();
    assert_eq!(children.len(), 6, "one child per climber");
    // Climber 0's child is worse, climber 1's as fit, the others fitter.
    complete(&mut island, &|i, _| match i {
        0 => -1.0,
        1 => 1.0,
        _ => 10.0 + i as f64,
    });
    let now: Vec<_> = island.members().iter().map(|m| m.plan.clone()).collect();
    assert_eq!(now[0], first[0], "a worse child is refused");
    assert_eq!(now[1], children[1], "an equal child is taken");
    for i in 2..6 {
        assert_eq!(now[i], children[i]);
    }
}

#[test]
fn a_stalled_climber_starts_again() {
    let mut island = Island::new_with(0, 1, params(), genes(), Strategy::Rmhc).expect("island");
    complete(&mut island, &|_, _| 5.0);
    // Three steps without a strict gain, then a fresh start replaces climber 0 whatever its
    // fitness.
    for _ in 0..3 {
        island.breed();
        complete(&mut island, &|_, _| 5.0);
    }
    island.breed();
    let fresh = island.batch()[0].clone();
    complete(&mut island, &|_, _| -100.0);
    assert_eq!(island.members()[0].plan, fresh);
    assert_eq!(island.members()[0].eval.fitness, -100.0);
}

#[test]
fn the_memetic_ga_breeds_a_quarter_from_its_fittest_member() {
    let mut island = Island::new_with(0, 1, params(), genes(), Strategy::Memetic).expect("island");
    complete(&mut island, &|i, _| if i == 4 { 50.0 } else { i as f64 });
    let top = island.members()[4].plan.clone();
    island.breed();
    let batch = island.batch();
    // The last quarter (at least one) of the children: one operator away from the top plan.
    let last = batch.last().expect("children");
    let diff = last.len().abs_diff(top.len());
    assert!(diff <= 1, "{last:?} against {top:?}");
    if diff == 0 {
        assert!(last.iter().zip(&top).filter(|(a, b)| a != b).count() <= 1);
    }
}

#[test]
fn the_gait_search_starts_from_crawl_gaits() {
    let island = Island::new_with(0, 1, params(), genes(), Strategy::Gait).expect("island");
    for plan in island.batch() {
        // A crawl: body moves and leg steps, periodic after the body's rise.
        assert!(plan.iter().all(|g| genes().contains(g)));
        assert!(
            plan.iter().any(|g| g.get() % 100 == 1 && g.get() > 100),
            "{plan:?}"
        );
    }
}

#[test]
fn every_strategy_gives_the_same_bits_for_the_same_seed() {
    for s in Strategy::ALL {
        let run = || {
            let mut island = Island::new_with(2, 9, params(), genes(), s).expect("island");
            for g in 0..8 {
                complete(&mut island, &|i, p| (p.len() * 3 + i + g) as f64 % 17.0);
                island.breed();
            }
            island
        };
        assert_eq!(run(), run(), "{s:?}");
    }
}
