//! A start given as measured ([`Simulator::started_from`], `plan --start-state`): the scenario's
//! own start given so gives the same bits; a robot that cannot stand so is refused, saying why.

use proptest::prelude::*;
use selfplan_proto::{Inventory, ModuleId};
use selfplan_sim::{LimbRole, RobotModel, SimConfig, Simulator, StartState, Step};

fn step() -> Simulator {
    let mut cfg = SimConfig::with_goal(0.65);
    cfg.feet_goal.on_top_tread = true;
    let steps = [Step {
        at: 0.508,
        rise: 0.127,
        run: None,
    }];
    Simulator::new(RobotModel::paper(), cfg, &steps, &Inventory::paper()).expect("a valid start")
}

/// The start of `sim` as a measured state.
fn measured(sim: &Simulator) -> StartState {
    let s = sim.start();
    let (roll, pitch, yaw) = s.body_rot.euler_angles();
    StartState {
        body_position: s.body_pos.into(),
        body_rpy: [roll, pitch, yaw],
        feet: s
            .limbs
            .iter()
            .zip(&sim.robot().limbs)
            .filter(|(_, m)| m.role == LimbRole::Leg)
            .map(|(l, _)| l.foothold.into())
            .collect(),
        energy: 0.0,
    }
}

fn ids(v: &[u16]) -> Vec<ModuleId> {
    v.iter().copied().map(ModuleId).collect()
}

/// Modules of the step's reduced inventory.
const GENES: [u16; 12] = [1, 2, 5, 6, 101, 201, 301, 401, 110, 210, 310, 410];

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn the_scenario_start_given_as_measured_gives_the_same_bits(
        genes in proptest::collection::vec(proptest::sample::select(&GENES[..]), 1..60)
    ) {
        let plain = step();
        let given = step().started_from(&measured(&plain)).expect("the start itself");
        let plan = ids(&genes);
        prop_assert!(plain.evaluate(&plan).same_bits(&given.evaluate(&plan)));
    }
}

#[test]
fn energy_spent_before_counts_against_the_budget() {
    let plain = step();
    let mut m = measured(&plain);
    m.energy = 5.0;
    let given = step().started_from(&m).expect("a start");
    let plan = ids(&[1, 401, 301, 2, 201, 101]);
    let (a, b) = (plain.evaluate(&plan), given.evaluate(&plan));
    assert_eq!(a.executed, b.executed);
    assert!(
        (b.energy - a.energy - 5.0).abs() < 1e-9,
        "{} {}",
        a.energy,
        b.energy
    );
    // The body 5 mm further on over the same feet: the plan runs from there.
    let mut m = measured(&plain);
    m.body_position[0] += 0.005;
    let ahead = step().started_from(&m).expect("a start");
    assert!(!ahead.evaluate(&plan).same_bits(&a));
    let (here, there) = (plain.evaluate(&[]), ahead.evaluate(&[]));
    assert!(
        there.distance < here.distance,
        "{} {}",
        there.distance,
        here.distance
    );
}

#[test]
fn a_robot_that_cannot_stand_so_is_refused_with_the_reason() {
    let plain = step();
    let good = measured(&plain);
    let refused = |edit: &dyn Fn(&mut StartState)| -> String {
        let mut s = good.clone();
        edit(&mut s);
        match step().started_from(&s) {
            Err(e) => e.to_string(),
            Ok(_) => panic!("accepted: {s:?}"),
        }
    };
    let e = refused(&|s| {
        s.feet.pop();
    });
    assert!(e.contains("3 feet given, the robot has 4 legs"), "{e}");
    let e = refused(&|s| s.feet[0][2] = 0.01);
    assert!(
        e.contains("limb 1's foot at z = 0.0100") && e.contains("contact_tolerance"),
        "{e}"
    );
    let e = refused(&|s| s.body_position[0] = f64::NAN);
    assert!(e.contains("not a finite number"), "{e}");
    let e = refused(&|s| s.energy = -1.0);
    assert!(e.contains("negative"), "{e}");
    // A foot beside the step's riser (x = 0.508), within its radius of the edge, and out of
    // the leg's reach.
    let e = refused(&|s| s.feet[0][0] = 0.505);
    assert!(e.contains("the start pose violates"), "{e}");
    // The body far ahead of its feet: out of the legs' reach.
    let e = refused(&|s| s.body_position[0] += 0.3);
    assert!(e.contains("the start pose violates"), "{e}");
    // A foot in the body's frame where nothing can hold the robot up: all four feet on one
    // point under the body's front is outside static stability or reach.
    let e = refused(&|s| {
        for f in &mut s.feet {
            *f = [0.2, 0.0, 0.0];
        }
    });
    assert!(e.contains("the start pose violates"), "{e}");
}
