//! Each constraint triggered and not triggered, module semantics, and determinism.

use proptest::prelude::*;
use selfplan_proto::{Constraint, Inventory, ModuleId};
use selfplan_sim::{RobotModel, SimConfig, SimError, Simulator, Step};

fn sim_with(robot: RobotModel, cfg: SimConfig, steps: &[Step]) -> Simulator {
    Simulator::new(robot, cfg, steps, &Inventory::paper()).expect("a valid start")
}

fn flat() -> Simulator {
    sim_with(RobotModel::paper(), SimConfig::with_goal(0.6), &[])
}

fn plan(ids: &[u16]) -> Vec<ModuleId> {
    ids.iter().copied().map(ModuleId).collect()
}

/// Runs `ids` and returns the constraint that stopped it (None when every module executed).
fn stopped_by(sim: &Simulator, ids: &[u16]) -> Option<(Constraint, u32)> {
    let e = sim.evaluate(&plan(ids));
    e.stop.map(|s| (s.constraint, s.module_index))
}

#[test]
fn kinematic_limit_raising_the_body_out_of_reach() {
    let sim = flat();
    assert_eq!(stopped_by(&sim, &[5]), None);
    assert_eq!(
        stopped_by(&sim, &[5, 5, 5]),
        Some((Constraint::KinematicLimit, 2))
    );
}

#[test]
fn kinematic_limit_on_a_joint() {
    let sim = flat();
    // Sway right so the left legs can lift, then step limb 1 inwards past its hip-yaw range.
    let e = sim.evaluate(&plan(&[4, 4, 104, 104, 104, 104, 104, 104, 104]));
    let stop = e.stop.expect("stops");
    assert_eq!(stop.constraint, Constraint::KinematicLimit);
    assert!(stop.detail.contains("hip_yaw"), "{}", stop.detail);
}

#[test]
fn terrain_interference_body_lowered_into_the_ground() {
    let sim = flat();
    assert_eq!(stopped_by(&sim, &[6, 6, 6]), None);
    assert_eq!(
        stopped_by(&sim, &[6, 6, 6, 6]),
        Some((Constraint::TerrainInterference, 3))
    );
}

#[test]
fn terrain_interference_body_driven_into_a_riser() {
    // A riser 6 in ahead of the body's centre, 5 in high: the body's front (4 in ahead, bottom
    // at 4 in) meets it after 2 in forward.
    let riser = [Step {
        at: 0.1524 + 0.001,
        rise: 0.127,
        run: None,
    }];
    let sim = sim_with(RobotModel::paper(), SimConfig::with_goal(1.0), &riser);
    assert_eq!(stopped_by(&sim, &[1]), None);
    let stop = sim.evaluate(&plan(&[1, 1, 1])).stop.expect("stops");
    assert_eq!(stop.constraint, Constraint::TerrainInterference, "{stop:?}");
    assert!(stop.detail.contains("body"), "{}", stop.detail);
}

#[test]
fn limb_interference_between_legs_on_one_side() {
    // Hips 2 in apart on each side: limb 3 stepping forward meets limb 1.
    let mut robot = RobotModel::paper();
    for l in robot.limbs.iter_mut().filter(|l| l.id <= 4) {
        l.mount[0] = l.mount[0].signum() * 0.0254;
    }
    let sim = sim_with(robot, SimConfig::with_goal(1.0), &[]);
    let e = sim.evaluate(&plan(&[4, 4, 301, 301, 301, 301, 301]));
    let stop = e.stop.expect("stops");
    assert_eq!(stop.constraint, Constraint::LimbInterference, "{stop:?}");
    assert!(
        stop.detail.contains("limb 1") && stop.detail.contains("limb 3"),
        "{}",
        stop.detail
    );
    assert_eq!(stopped_by(&sim, &[4, 4, 301]), None);
}

#[test]
fn static_stability_lifting_a_leg_on_the_diagonal() {
    let sim = flat();
    // The centre of mass lies near the diagonal: lifting limb 1 leaves it outside the margin.
    assert_eq!(
        stopped_by(&sim, &[105]),
        Some((Constraint::StaticStability, 0))
    );
    // Swayed to the right, the left legs may lift.
    assert_eq!(stopped_by(&sim, &[4, 4, 105]), None);
}

#[test]
fn static_stability_body_past_the_front_feet() {
    let sim = flat();
    assert_eq!(stopped_by(&sim, &[1, 1, 1]), None);
    assert_eq!(
        stopped_by(&sim, &[1, 1, 1, 1, 1, 1]),
        Some((Constraint::StaticStability, 4))
    );
}

#[test]
fn actuator_saturation_on_three_legs() {
    // Some torque limit carries the swayed robot on four legs but not on three.
    let found = (10..40).map(|t| f64::from(t) / 10.0).find(|&limit| {
        let mut weak = RobotModel::paper();
        weak.limb_model.hip_pitch.torque = limit;
        weak.limb_model.knee.torque = limit;
        let Ok(sim) = Simulator::new(weak, SimConfig::with_goal(0.6), &[], &Inventory::paper())
        else {
            return false;
        };
        stopped_by(&sim, &[4, 4]).is_none()
            && stopped_by(&sim, &[4, 4, 105]) == Some((Constraint::ActuatorSaturation, 2))
    });
    assert!(found.is_some(), "no limit separates four legs from three");
    // The paper robot's limits carry the same pose.
    assert_eq!(stopped_by(&flat(), &[4, 4, 105]), None);
}

#[test]
fn actuator_saturation_at_the_start_is_a_bad_start() {
    let mut weak = RobotModel::paper();
    weak.limb_model.knee.torque = 0.05;
    weak.limb_model.hip_pitch.torque = 0.05;
    let err = Simulator::new(weak, SimConfig::with_goal(0.6), &[], &Inventory::paper());
    assert!(
        matches!(
            err,
            Err(SimError::BadStart {
                constraint: Constraint::ActuatorSaturation,
                ..
            })
        ),
        "{err:?}"
    );
}

#[test]
fn power_budget() {
    let mut cfg = SimConfig::with_goal(0.6);
    cfg.energy.budget = 0.1;
    let sim = sim_with(RobotModel::paper(), cfg, &[]);
    assert_eq!(stopped_by(&sim, &[1]), Some((Constraint::Power, 0)));
    assert_eq!(stopped_by(&flat(), &[1]), None);
}

#[test]
fn inapplicable_modules_are_violations_not_no_ops() {
    let sim = flat();
    // A standing foot cannot be lowered; a foot at home cannot go home; no wheels; no limb 7.
    assert_eq!(
        stopped_by(&sim, &[106]),
        Some((Constraint::Inapplicable, 0))
    );
    assert_eq!(
        stopped_by(&sim, &[110]),
        Some((Constraint::Inapplicable, 0))
    );
    assert_eq!(stopped_by(&sim, &[51]), Some((Constraint::Inapplicable, 0)));
    assert_eq!(
        stopped_by(&sim, &[911]),
        Some((Constraint::Inapplicable, 0))
    );
    assert_eq!(stopped_by(&sim, &[910, 911]), None);
    assert_eq!(
        stopped_by(&sim, &[701]),
        Some((Constraint::Inapplicable, 0))
    );
}

#[test]
fn a_lifted_foot_is_lowered_to_the_terrain_and_stands_again() {
    let sim = flat();
    let out = sim.run(&plan(&[4, 4, 105, 101, 106]), |_, _| {});
    assert_eq!(out.evaluation.executed, 5, "{:?}", out.evaluation.stop);
    let foot = &out.state.limbs[0];
    assert!(foot.contact);
    assert!(foot.foothold.z.abs() < 1e-12, "contact point on the ground");
    assert!(
        (foot.tip.z - 0.008).abs() < 1e-12,
        "the foot sphere's centre a radius above"
    );
    assert!((foot.tip.x - (0.1016 + 0.0254)).abs() < 1e-9);
}

#[test]
fn a_step_places_the_foot_on_a_higher_tread() {
    // A 2 in step just ahead of the front feet: stepping limb 1 forward lands on top of it.
    let riser = [Step {
        at: 0.11,
        rise: 0.0508,
        run: None,
    }];
    let sim = sim_with(RobotModel::paper(), SimConfig::with_goal(1.0), &riser);
    let out = sim.run(&plan(&[4, 4, 101]), |_, _| {});
    assert_eq!(out.evaluation.executed, 3, "{:?}", out.evaluation.stop);
    assert!((out.state.limbs[0].foothold.z - 0.0508).abs() < 1e-12);
}

#[test]
fn the_goal_needs_the_body_past_goal_x_and_every_leg_standing() {
    let sim = sim_with(RobotModel::paper(), SimConfig::with_goal(0.05), &[]);
    let e = sim.evaluate(&plan(&[1, 1, 6, 6]));
    assert!(e.reached);
    assert_eq!(e.executed, 2, "stops at the goal");
    assert!(e.stop.is_none());
    let e = sim.evaluate(&plan(&[1]));
    assert!(!e.reached);
    assert!(e.fitness < 50.0);
    // A raised leg at the goal line is not standing on its legs.
    let e = sim.evaluate(&plan(&[4, 4, 1, 305, 1]));
    assert!(!e.reached || e.executed == 5);
}

#[test]
fn progress_raises_fitness() {
    let sim = flat();
    let one = sim.evaluate(&plan(&[1])).fitness;
    let none = sim.evaluate(&plan(&[])).fitness;
    let back = sim.evaluate(&plan(&[2])).fitness;
    assert!(one > none && none > back, "{one} {none} {back}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    /// Any plan of paper ids (or not) simulates without panicking, twice to the same bits.
    #[test]
    fn any_plan_is_deterministic(ids in proptest::collection::vec(0u16..1000, 0..60)) {
        let sim = flat();
        let p = plan(&ids);
        let a = sim.evaluate(&p);
        let b = sim.evaluate(&p);
        prop_assert_eq!(a.fitness.to_bits(), b.fitness.to_bits());
        prop_assert_eq!(a.energy.to_bits(), b.energy.to_bits());
        prop_assert_eq!(a.executed, b.executed);
        prop_assert!(a.executed as usize <= ids.len());
        prop_assert!(a.fitness.is_finite());
    }

    /// The simulation looks only at the executed prefix and the stopping module.
    #[test]
    fn genes_after_the_stop_are_never_looked_at(
        ids in proptest::collection::vec(prop::sample::select(vec![1u16, 2, 3, 4, 5, 6, 13, 14, 101, 105, 106, 110, 201, 301, 401, 410]), 1..40),
        tail in proptest::collection::vec(0u16..1000, 0..20),
    ) {
        let sim = flat();
        let a = sim.evaluate(&plan(&ids));
        if let Some(s) = &a.stop {
            let mut longer = plan(&ids[..=s.module_index as usize]);
            longer.extend(plan(&tail));
            let b = sim.evaluate(&longer);
            prop_assert_eq!(a, b);
        }
    }
}

fn with_macro(modules: &[u16]) -> Simulator {
    let mut inv = Inventory::paper();
    inv.add_macro(selfplan_proto::Macro {
        id: ModuleId(1001),
        name: "test".into(),
        modules: plan(modules),
    })
    .expect("a valid macro");
    Simulator::new(RobotModel::paper(), SimConfig::with_goal(0.6), &[], &inv).expect("start")
}

#[test]
fn a_macro_runs_as_its_constituents_and_counts_as_one_gene() {
    let sim = with_macro(&[4, 4, 5]);
    let m = sim.evaluate(&plan(&[1001, 1]));
    let p = sim.evaluate(&plan(&[4, 4, 5, 1]));
    assert_eq!(m.executed, 2, "the macro is one gene");
    assert_eq!(p.executed, 4);
    assert_eq!(m.fitness.to_bits(), p.fitness.to_bits());
    assert_eq!(m.energy.to_bits(), p.energy.to_bits());
    assert_eq!(m.stop, None);
}

#[test]
fn a_macro_stops_at_its_first_violating_constituent_with_partial_credit() {
    // Sway, body up (fine, twice), then up again: out of reach at the fourth constituent.
    let sim = with_macro(&[3, 5, 5, 5, 3]);
    let m = sim.evaluate(&plan(&[1, 1001, 1]));
    let p = sim.evaluate(&plan(&[1, 3, 5, 5, 5]));
    let stop = m.stop.expect("the macro stops");
    assert_eq!(stop.constraint, Constraint::KinematicLimit);
    assert_eq!(stop.module_index, 1, "the gene that stopped");
    assert_eq!(stop.module, ModuleId(1001));
    assert!(
        stop.detail.contains("constituent 4 (005) of macro 1001"),
        "{}",
        stop.detail
    );
    assert_eq!(m.executed, 1);
    // Credit for the constituents that ran: the same state as the primitive plan's.
    assert_eq!(m.fitness.to_bits(), p.fitness.to_bits());
    assert_eq!(m.distance.to_bits(), p.distance.to_bits());
}

#[test]
fn macros_outside_their_range_or_of_unknown_modules_are_refused() {
    let mut inv = Inventory::paper();
    let m = |id: u16, modules: &[u16]| selfplan_proto::Macro {
        id: ModuleId(id),
        name: "x".into(),
        modules: plan(modules),
    };
    assert!(inv.add_macro(m(999, &[1])).is_err());
    assert!(inv.add_macro(m(1001, &[])).is_err());
    assert!(inv.add_macro(m(1001, &[1, 777])).is_err());
    assert!(inv.add_macro(m(1001, &[1, 2])).is_ok());
    assert!(inv.add_macro(m(1001, &[1])).is_err(), "taken");
    assert!(
        inv.add_macro(m(1002, &[1001])).is_err(),
        "macros of primitives only"
    );
    assert_eq!(inv.expand(&plan(&[3, 1001, 4])), plan(&[3, 1, 2, 4]));
    assert!(inv.contains(ModuleId(1001)));
}
