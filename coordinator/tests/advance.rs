//! Conservative advancement is as safe as checking every grid pose: on the shipped plans and on
//! random plans of shipped scenarios (steps, stairs, boxes, a map), a simulator that skips the
//! poses its certificates cover stops at the same module, for the same constraint, as one that
//! checks every pose of a grid four times finer than the old fixed half-radius step; it executes
//! the same modules and reaches the goal alike. Energy is integrated over the poses checked, so
//! it may differ a little (and with it a power stop at the budget's edge: compared apart).

use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use selfplan_coordinator::{Scenario, build_sim, prepare};
use selfplan_proto::{Constraint, Evaluation, ModuleId};
use selfplan_sim::Simulator;
use std::path::PathBuf;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn load(name: &str) -> Scenario {
    Scenario::load(&root().join("scenarios").join(format!("{name}.toml"))).expect("a scenario")
}

fn plan_of(name: &str) -> Vec<ModuleId> {
    let text = std::fs::read_to_string(root().join("plans").join(format!("{name}.json")))
        .expect("a shipped plan");
    let v: serde_json::Value = serde_json::from_str(&text).expect("JSON");
    v["plan"]
        .as_array()
        .expect("a plan")
        .iter()
        .map(|x| ModuleId(u16::try_from(x.as_u64().expect("an id")).expect("an id")))
        .collect()
}

/// Whether the two evaluations agree on everything but the energy (and a power stop).
fn agree(skip: &Evaluation, every: &Evaluation) -> Result<(), String> {
    let power = |e: &Evaluation| {
        e.stop
            .as_ref()
            .is_some_and(|s| s.constraint == Constraint::Power)
    };
    if power(skip) || power(every) {
        return Ok(());
    }
    let key = |e: &Evaluation| {
        (
            e.executed,
            e.reached,
            e.stop.as_ref().map(|s| (s.constraint, s.module_index)),
        )
    };
    if key(skip) != key(every) {
        return Err(format!(
            "skipping: {:?}\nevery pose: {:?}",
            skip.stop, every.stop
        ));
    }
    let rel = (skip.energy - every.energy).abs() / every.energy.max(1.0);
    if rel > 0.05 {
        return Err(format!(
            "energy {} against {} ({rel:.3})",
            skip.energy, every.energy
        ));
    }
    Ok(())
}

#[test]
fn the_shipped_plans_run_alike_skipping_and_checking_every_pose() {
    for name in [
        "step-5in",
        "walk-24in",
        "stairs-4x4in",
        "block",
        "boulder",
        "chimney",
        "dem",
        "gap",
        "rocks",
        "slope-15deg",
        "walk-48in-solar",
    ] {
        let sc = load(name);
        let skip = build_sim(&sc).expect("a simulator");
        let every = build_sim(&sc).expect("a simulator").with_every_grid_pose();
        let plan = plan_of(name);
        let (a, b) = (skip.evaluate(&plan), every.evaluate(&plan));
        if let Err(e) = agree(&a, &b) {
            panic!("{name}: {e}");
        }
        assert!(
            a.reached,
            "{name}: the shipped plan no longer reaches the goal: {a:?}"
        );
    }
}

/// A simulator pair and the genes a search would draw from (the filters' reduced inventory).
fn pair(name: &str) -> (Simulator, Simulator, Vec<ModuleId>) {
    let p = prepare(load(name)).expect("prepared");
    let every = build_sim(&p.sc)
        .expect("a simulator")
        .with_every_grid_pose();
    (p.sim, every, p.genes)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn random_plans_stop_alike_skipping_and_checking_every_pose(
        which in 0usize..5,
        seed in any::<u64>(),
        len in 1usize..80,
    ) {
        let name = ["step-5in", "stairs-4x4in", "walk-24in", "boulder", "dem"][which];
        let (skip, every, genes) = pair(name);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        // A real plan's prefix with random genes after it, and a plan of random genes alone:
        // the first goes where a search goes (near the step), the second fails early.
        let shipped = plan_of(match name {
            "stairs-4x4in" => "stairs-4x4in",
            "walk-24in" => "walk-24in",
            "boulder" => "boulder",
            "dem" => "dem",
            _ => "step-5in",
        });
        let cut = rng.random_range(0..shipped.len());
        let mut mixed: Vec<ModuleId> = shipped[..cut].to_vec();
        for _ in 0..len {
            mixed.push(genes[rng.random_range(0..genes.len())]);
        }
        let random: Vec<ModuleId> = (0..len).map(|_| genes[rng.random_range(0..genes.len())]).collect();
        for plan in [&mixed, &random] {
            let (a, b) = (skip.evaluate(plan), every.evaluate(plan));
            prop_assert!(agree(&a, &b).is_ok(), "{name} seed {seed}: {}", agree(&a, &b).unwrap_err());
        }
    }
}
