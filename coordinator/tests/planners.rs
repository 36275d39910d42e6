//! The baseline planners on the real simulator: beam search's expansion and pruning, the
//! budget accounting of every planner, and determinism (the same seed, the same bits, whatever
//! the threads).

use selfplan_coordinator::study::planners::{
    BeamParams, BestFirstParams, Node, RmhcParams, beam, best_first, expand, prune, random_search,
    rmhc,
};
use selfplan_coordinator::{Prepared, Scenario, ThreadedEvaluator, prepare};
use selfplan_island::{Purpose, derive_rng};
use selfplan_sim::{IncrementalSpec, Resume};
use std::path::Path;
use std::sync::atomic::AtomicBool;

fn walk() -> Prepared {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/walk-24in.toml");
    prepare(Scenario::load(&path).expect("scenario")).expect("prepared")
}

fn start(p: &Prepared) -> Node {
    let (o, _) = p
        .sim
        .run_from(Resume::Start, &[], &mut |_, _| {}, &mut |_, _| {});
    Node {
        plan: Vec::new(),
        eval: o.evaluation,
        state: o.state,
    }
}

#[test]
fn a_level_expands_every_gene_of_every_node_in_order_and_keeps_the_fittest_alive() {
    let p = walk();
    let nodes = vec![start(&p)];
    let children = expand(&p.sim, &nodes, &p.genes, 1);
    assert_eq!(children.len(), p.genes.len());
    for ((c, applied), g) in children.iter().zip(&p.genes) {
        assert_eq!(c.plan, vec![*g]);
        assert!(*applied >= 1);
        // The same as a simulation from the start.
        assert_eq!(c.eval, p.sim.evaluate(&c.plan));
    }
    let alive = children
        .iter()
        .filter(|(c, _)| c.eval.stop.is_none())
        .count();
    let mut tie = derive_rng(1, 0, Purpose::Baseline);
    let kept = prune(children.into_iter().map(|(c, _)| c).collect(), 4, &mut tie);
    assert!(kept.len() <= 4 && kept.len() <= alive && !kept.is_empty());
    assert!(
        kept.iter().all(|n| n.eval.stop.is_none()),
        "dead ends are dropped"
    );
    assert!(
        kept.windows(2)
            .all(|w| w[0].eval.fitness >= w[1].eval.fitness),
        "fittest first"
    );
    // Two threads expand to the same children in the same order.
    let one = expand(&p.sim, &kept, &p.genes, 1);
    let two = expand(&p.sim, &kept, &p.genes, 2);
    assert_eq!(one.len(), kept.len() * p.genes.len());
    for ((a, ma), (b, mb)) in one.iter().zip(&two) {
        assert_eq!((&a.plan, &a.eval, ma), (&b.plan, &b.eval, mb));
    }
}

/// The stop flag of a run nobody stops.
static GO: AtomicBool = AtomicBool::new(false);

#[test]
fn a_raised_stop_ends_every_planner_at_once() {
    let p = walk();
    let ga = &p.sc.ga;
    let spec = IncrementalSpec::default();
    let stop = AtomicBool::new(true);
    let budget = 1_000_000_000;
    let r = random_search(
        &p.genes,
        ga,
        budget,
        5,
        &mut ThreadedEvaluator::new(&p.sim, 2, spec),
        &stop,
    );
    assert_eq!(
        r.evaluations, 0,
        "random looks at the flag before each batch"
    );
    let params = RmhcParams {
        climbers: 4,
        restart_after: 20,
    };
    let r = rmhc(
        &p.genes,
        ga,
        &params,
        budget,
        5,
        &mut ThreadedEvaluator::new(&p.sim, 2, spec),
        &stop,
    );
    assert!(
        r.evaluations <= 4,
        "rmhc stops after its climbers' first plans: {}",
        r.evaluations
    );
    let w = BeamParams {
        width: 100_000,
        threads: 2,
    };
    let r = beam(&p.sim, &p.genes, ga, &w, budget, 5, &stop);
    assert_eq!(r.evaluations, 0, "beam looks at the flag before each level");
}

#[test]
fn every_planner_keeps_to_its_budget_and_repeats_itself() {
    let p = walk();
    let ga = &p.sc.ga;
    let spec = IncrementalSpec::default();
    for budget in [1, 37, 500] {
        let r = random_search(
            &p.genes,
            ga,
            budget,
            5,
            &mut ThreadedEvaluator::new(&p.sim, 2, spec),
            &GO,
        );
        assert_eq!(
            r.evaluations, budget,
            "random spends its budget on the walk"
        );
        assert!(r.modules >= budget, "each plan applies a module at least");
        let params = RmhcParams {
            climbers: 4,
            restart_after: 20,
        };
        let a = rmhc(
            &p.genes,
            ga,
            &params,
            budget,
            5,
            &mut ThreadedEvaluator::new(&p.sim, 2, spec),
            &GO,
        );
        let b = rmhc(
            &p.genes,
            ga,
            &params,
            budget,
            5,
            &mut ThreadedEvaluator::new(&p.sim, 1, spec),
            &GO,
        );
        assert!(a.evaluations <= budget);
        // The same seed, the same run, on any number of threads; only the modules applied
        // depend on which thread found which kept state first (documented).
        assert_eq!(
            (a.evaluations, a.first_success.map(|f| f.0), &a.best),
            (b.evaluations, b.first_success.map(|f| f.0), &b.best),
            "the same seed, the same run, on any number of threads"
        );
        let w = BeamParams {
            width: 3,
            threads: 2,
        };
        let x = beam(&p.sim, &p.genes, ga, &w, budget, 5, &GO);
        let y = beam(
            &p.sim,
            &p.genes,
            ga,
            &BeamParams { threads: 1, ..w },
            budget,
            5,
            &GO,
        );
        assert!(x.evaluations <= budget, "{} > {budget}", x.evaluations);
        assert_eq!(x.modules, y.modules);
        assert_eq!(x.best, y.best);
    }
}

#[test]
fn hill_climbing_climbs() {
    let p = walk();
    let spec = IncrementalSpec::default();
    let params = RmhcParams {
        climbers: 4,
        restart_after: 400,
    };
    let first = rmhc(
        &p.genes,
        &p.sc.ga,
        &params,
        4,
        2,
        &mut ThreadedEvaluator::new(&p.sim, 2, spec),
        &GO,
    );
    let later = rmhc(
        &p.genes,
        &p.sc.ga,
        &params,
        4000,
        2,
        &mut ThreadedEvaluator::new(&p.sim, 2, spec),
        &GO,
    );
    let f = |r: &selfplan_coordinator::study::planners::PlannerRun| {
        r.best.as_ref().map(|b| b.eval.fitness)
    };
    assert!(
        f(&later) > f(&first),
        "{:?} then {:?}",
        f(&first),
        f(&later)
    );
}

#[test]
fn best_first_keeps_to_its_budget_repeats_itself_and_walks() {
    let p = walk();
    let ga = &p.sc.ga;
    for budget in [1, 29, 300] {
        let params = BestFirstParams {
            threads: 2,
            ..BestFirstParams::default()
        };
        let a = best_first(&p.sim, &p.genes, ga, &params, budget, 5, &GO);
        let b = best_first(
            &p.sim,
            &p.genes,
            ga,
            &BestFirstParams {
                threads: 1,
                ..params
            },
            budget,
            5,
            &GO,
        );
        assert!(a.evaluations <= budget, "{} > {budget}", a.evaluations);
        assert_eq!(
            a.evaluations, budget,
            "an open plan is always there on the walk"
        );
        assert_eq!(
            (a.modules, &a.best),
            (b.modules, &b.best),
            "threads do not matter"
        );
    }
    // With its default weight it walks the 24 in well within the scenario's budget, and each
    // evaluation is one module appended and simulated.
    let r = best_first(
        &p.sim,
        &p.genes,
        ga,
        &BestFirstParams::default(),
        50_000,
        1,
        &GO,
    );
    let (e, m) = r.first_success.expect("the walk is reached");
    assert_eq!(e, m, "one module per evaluation");
    assert!(r.best.expect("a best").eval.reached);
    let stop = AtomicBool::new(true);
    let r = best_first(
        &p.sim,
        &p.genes,
        ga,
        &BestFirstParams::default(),
        1000,
        1,
        &stop,
    );
    assert_eq!(
        r.evaluations, 0,
        "a raised stop is heard before the first expansion"
    );
}
