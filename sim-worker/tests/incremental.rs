//! Incremental evaluation is exact: a plan evaluated from a kept state of a shared prefix gets
//! the same bits as from the start, for children of random cuts, mutations, insertions and
//! deletions of a real step plan, with a macro among the genes, whatever the store's spacing and
//! bound; the store stays within its bound. A simulator started after a prefix (re-planning)
//! gives a plan the figures of the prefix and the plan run from the start.

use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use selfplan_proto::{Evaluation, Inventory, Macro, ModuleId};
use selfplan_sim::{
    RobotModel, SimConfig, SimError, Simulator, StateStore, Step, evaluate_kept, same_bits,
};

/// The macro's id in [`step`]'s inventory.
const MACRO: ModuleId = ModuleId(1001);

/// The shipped step plan (`plans/step-5in.json`): 157 modules executed before the goal (seed 3's plan, one that holds in MuJoCo).
fn step_plan() -> Vec<ModuleId> {
    let text = include_str!("../../plans/step-5in.json");
    let v: serde_json::Value = serde_json::from_str(text).expect("the shipped plan is JSON");
    v["plan"]
        .as_array()
        .expect("a plan array")
        .iter()
        .map(|x| {
            ModuleId(
                x.as_u64()
                    .and_then(|x| u16::try_from(x).ok())
                    .expect("an id"),
            )
        })
        .collect()
}

/// The 5 in step of `scenarios/step-5in.toml`, with the shipped plan's genes 20..32 as a macro.
fn step() -> Simulator {
    let mut inv = Inventory::paper();
    inv.add_macro(Macro {
        id: MACRO,
        name: "twelve".into(),
        modules: step_plan()[20..32].to_vec(),
    })
    .expect("a valid macro");
    let steps = [Step {
        at: 0.508,
        rise: 0.127,
        run: None,
    }];
    Simulator::new(
        RobotModel::paper(),
        SimConfig::with_goal(0.65),
        &steps,
        &inv,
    )
    .expect("a valid start")
}

fn genes() -> Vec<ModuleId> {
    let mut g: Vec<ModuleId> = step_plan();
    g.sort_unstable();
    g.dedup();
    g.push(MACRO);
    g
}

#[test]
fn the_shipped_plan_reaches_the_goal_from_the_start_and_through_the_store() {
    let sim = step();
    let plan = step_plan();
    let mut store = StateStore::new(4, 64 << 20);
    let full = sim.evaluate(&plan);
    assert!(full.executed > 100, "{full:?}");
    assert!(same_bits(&evaluate_kept(&sim, &mut store, &plan), &full));
    // Again: resumed from the last kept state before the goal.
    assert!(same_bits(&evaluate_kept(&sim, &mut store, &plan), &full));
    let st = store.stats();
    assert_eq!((st.plans, st.resumed), (2, 1), "{st:?}");
    assert!(st.genes_skipped >= u64::from(full.executed) - 4, "{st:?}");
}

#[test]
fn a_child_is_simulated_only_from_where_it_differs() {
    let sim = step();
    let parent = step_plan();
    let mut store = StateStore::new(4, 64 << 20);
    evaluate_kept(&sim, &mut store, &parent);
    let applied = store.stats().modules_applied;
    let mut child = parent.clone();
    child[90] = ModuleId(1);
    let e = evaluate_kept(&sim, &mut store, &child);
    assert!(same_bits(&e, &sim.evaluate(&child)));
    let st = store.stats();
    assert_eq!(
        st.genes_skipped, 88,
        "resumed at the kept state after 88 genes: {st:?}"
    );
    assert!(st.modules_applied - applied < u64::from(e.executed) + 1 - 88 + 12);
}

#[test]
fn a_child_resumes_where_its_parent_stopped_between_kept_multiples() {
    let sim = step();
    let genes = genes();
    // A parent that stops at a gene count that is not a multiple of the spacing.
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let (parent, stopped) = std::iter::repeat_with(|| {
        let mut p = step_plan();
        let i = rng.random_range(30..120);
        p[i] = genes[rng.random_range(0..genes.len())];
        let e = sim.evaluate(&p);
        (p, e)
    })
    .take(500)
    .find(|(_, e)| !e.reached && e.executed % 4 != 0 && e.executed > 8)
    .expect("some mutation stops the plan off the spacing");
    let mut store = StateStore::new(4, 64 << 20);
    evaluate_kept(&sim, &mut store, &parent);
    let at = stopped.executed as usize;
    let mut child = parent.clone();
    child[at] = genes
        .iter()
        .copied()
        .find(|&g| g != parent[at])
        .expect("two genes");
    let e = evaluate_kept(&sim, &mut store, &child);
    assert!(same_bits(&e, &sim.evaluate(&child)));
    assert_eq!(
        store.stats().genes_skipped,
        at as u64,
        "resumed at the parent's stop, {at} genes: {:?}",
        store.stats()
    );
}

#[test]
fn a_macro_that_stops_part_way_leaves_no_state_for_its_prefix() {
    // A macro stopped after some of its constituents leaves their state: not the state after
    // the genes before it, which a child differing at the macro would resume from.
    let sim = step();
    let base = step_plan();
    let parent = (0..base.len())
        .map(|i| {
            let mut p = base.clone();
            p.insert(i, MACRO);
            p
        })
        .find(|p| {
            let e = sim.evaluate(p);
            e.stop
                .as_ref()
                .is_some_and(|s| s.module == MACRO && !s.detail.starts_with("constituent 1 "))
        })
        .expect("the macro stops part-way somewhere in the step plan");
    let at = sim.evaluate(&parent).executed as usize;
    let mut store = StateStore::new(3, 64 << 20);
    evaluate_kept(&sim, &mut store, &parent);
    let mut child = parent.clone();
    child[at] = base[at];
    let got = evaluate_kept(&sim, &mut store, &child);
    let full = sim.evaluate(&child);
    assert!(same_bits(&got, &full), "{got:?} != {full:?}");
}

#[test]
fn the_store_stays_within_its_bound() {
    let sim = step();
    let base = step_plan();
    let bound = 100_000;
    let mut store = StateStore::new(1, bound);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for _ in 0..40 {
        let mut p = base.clone();
        let i = rng.random_range(0..140);
        p[i] = ModuleId(1);
        assert!(same_bits(
            &evaluate_kept(&sim, &mut store, &p),
            &sim.evaluate(&p)
        ));
        assert!(store.stats().bytes <= bound as u64, "{:?}", store.stats());
    }
    assert!(store.stats().evicted > 0, "{:?}", store.stats());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]
    /// A plan run on a simulator started after its first k genes has the figures of the whole
    /// plan from the start (its executed count and stop counted from k), for mutants of the
    /// shipped plan that stop anywhere before, at or after k.
    #[test]
    fn a_plan_after_an_executed_prefix_has_the_whole_plans_figures(
        seed in any::<u64>(),
        cut in 0usize..150,
        site in 0usize..150,
    ) {
        let genes = genes();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut plan = step_plan();
        plan[site] = genes[rng.random_range(0..genes.len())];
        let whole = step().evaluate(&plan);
        match step().started_after(&plan[..cut]) {
            Ok(after) => {
                prop_assert!(whole.executed as usize >= cut || whole.reached);
                let rest = after.evaluate(&plan[cut..]);
                prop_assert_eq!(rest.fitness.to_bits(), whole.fitness.to_bits());
                prop_assert_eq!(rest.energy.to_bits(), whole.energy.to_bits());
                prop_assert_eq!(rest.distance.to_bits(), whole.distance.to_bits());
                prop_assert_eq!(rest.reached, whole.reached);
                if (whole.executed as usize) >= cut {
                    prop_assert_eq!(rest.executed as usize + cut, whole.executed as usize);
                }
                prop_assert_eq!(
                    rest.stop.as_ref().map(|s| s.module_index as usize + cut),
                    whole.stop.as_ref().map(|s| s.module_index as usize)
                );
            }
            Err(SimError::PrefixStops { executed, stop }) => {
                prop_assert_eq!(executed, cut);
                prop_assert_eq!(Some(stop.module_index), whole.stop.as_ref().map(|s| s.module_index));
                prop_assert!((stop.module_index as usize) < cut);
            }
            Err(e) => prop_assert!(false, "{e}"),
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]
    /// Children of random cuts (an independent cut in each parent), mutations, insertions and
    /// deletions near where their parents stopped, bred from the shipped step plan and each
    /// other, evaluate to the same bits through the store as from the start.
    #[test]
    fn evaluation_through_the_store_is_exact(
        seed in any::<u64>(),
        every in 1usize..6,
        bound in prop_oneof![Just(0usize), Just(40_000), Just(64usize << 20)],
    ) {
        let sim = step();
        let genes = genes();
        let mut store = StateStore::new(every, bound);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut plans: Vec<(Vec<ModuleId>, Evaluation)> = Vec::new();
        let first = step_plan();
        let e = sim.evaluate(&first);
        plans.push((first, e));
        for _ in 0..30 {
            let (a, ea) = &plans[rng.random_range(0..plans.len())];
            let (b, _) = &plans[rng.random_range(0..plans.len())];
            let near = |len: usize, executed: u32, rng: &mut ChaCha8Rng| {
                let end = (executed as usize + 1).min(len);
                end.saturating_sub(rng.random_range(0..8)).min(len)
            };
            let ca = near(a.len(), ea.executed, &mut rng);
            let cb = rng.random_range(0..=b.len());
            let mut child: Vec<ModuleId> = a[..ca].iter().chain(&b[cb..]).copied().collect();
            let site = ca.min(child.len());
            let gene = genes[rng.random_range(0..genes.len())];
            match rng.random_range(0..3) {
                0 if site < child.len() => child[site] = gene,
                1 => child.insert(site, gene),
                _ if site < child.len() => {
                    child.remove(site);
                }
                _ => {}
            }
            let got = evaluate_kept(&sim, &mut store, &child);
            let full = sim.evaluate(&child);
            prop_assert!(same_bits(&got, &full), "{got:?} != {full:?}");
            plans.push((child, full));
        }
        prop_assert!(store.stats().bytes <= bound as u64);
    }
}
