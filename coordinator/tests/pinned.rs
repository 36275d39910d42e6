//! A pinned regression: a short fixed-seed search on the shipped 5 in step must give the plan
//! and fitness committed here. Any change of results between versions (simulator, GA,
//! migration, filters, scenario files) shows here, and the commit that changes them must say why
//! and update the values.

use selfplan_coordinator::{Scenario, SearchFlags, prepare};
use selfplan_proto::plan_hash;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

/// (plan hash, fitness bits, evaluations) of seed 7 after 40 generations.
/// Changed with the default mix of strategies (ga, gait, memetic, memetic): the best is now a
/// gait island's crawl (fitness 36.995, at the riser).
/// Changed with conservative advancement on a grid 4x finer (issue 31): the same plan and
/// evaluations; its fitness moved in the 7th digit, the energy being integrated over the poses
/// checked, which the certificates choose (36.99529947008936).
/// Changed again when a motion's first stretch went certified before its torque rate was known
/// (issue 31): the same plan and evaluations, other poses checked (36.99531765134883); and
/// with tighter certificates (the shank's own turn, the thigh past the body's faces) and the
/// profile's body clearance from its lowest vertex: again other poses checked (36.995347558845836).
/// And when the thigh's faces were bounded by the cosine of angle plus turn and stability by
/// horizontal motion (issue 31): the same plan and evaluations, other poses checked
/// (36.99536036781833). And when the thigh's directions were bounded by a cone about the middle
/// of its joint ranges and the knee's horizontal motion by its own bound (issue 31): the same
/// plan and evaluations, other poses checked (36.995462051714235).
const PINNED: (u64, u64, u64) = (11_824_243_904_886_504_994, 4_630_403_465_719_202_503, 6166);

#[test]
fn a_short_fixed_seed_search_gives_the_pinned_plan() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/step-5in.toml");
    let mut sc = Scenario::load(std::path::Path::new(path)).expect("the shipped scenario");
    sc.stop.max_generations = Some(40);
    sc.stop.max_evaluations = None;
    sc.stop.stop_on_goal = false;
    let p = prepare(sc).expect("prepared");
    let flags = SearchFlags {
        in_process: true,
        threads: Some(2),
        quiet: true,
        ..SearchFlags::default()
    };
    let out = selfplan_coordinator::search(
        &flags,
        &p,
        7,
        &Arc::new(AtomicBool::new(false)),
        &mut selfplan_coordinator::QuietView,
    )
    .expect("the search runs");
    let best = out.best.expect("a best plan");
    let genes: Vec<u16> = best.plan.iter().map(|g| g.get()).collect();
    let got = (
        plan_hash(&genes),
        best.eval.fitness.to_bits(),
        out.evaluations,
    );
    assert_eq!(
        got, PINNED,
        "results drifted: best plan {genes:?}, fitness {}",
        best.eval.fitness
    );
}
