//! Regression tests of the honest model: the goal needs every foot on the top tread, every swing
//! phase is checked, geometry is exact and monotonic in the tolerance, the body keeps a clearance
//! and feet a margin from edges, contact forces only push, energy covers the work against gravity.

use proptest::prelude::*;
use selfplan_proto::{Constraint, Inventory, ModuleId};
use selfplan_sim::{FeetGoal, Phase, RobotModel, SimConfig, Simulator, Step};

fn plan(ids: &[u16]) -> Vec<ModuleId> {
    ids.iter().copied().map(ModuleId).collect()
}

fn sim(cfg: SimConfig, steps: &[Step]) -> Simulator {
    Simulator::new(RobotModel::paper(), cfg, steps, &Inventory::paper()).expect("a valid start")
}

/// The walk of `scenarios/walk-24in.toml`: flat ground, every default.
fn walk() -> Simulator {
    sim(SimConfig::with_goal(0.6096), &[])
}

fn stop_of(s: &Simulator, ids: &[u16]) -> Option<(Constraint, u32)> {
    s.evaluate(&plan(ids))
        .stop
        .map(|s| (s.constraint, s.module_index))
}

/// The phases and figures of every checked pose of a plan.
fn probes(s: &Simulator, ids: &[u16]) -> Vec<(usize, Phase, selfplan_sim::Figures, bool)> {
    let mut out = Vec::new();
    s.run_traced(&plan(ids), &mut |i, p| {
        out.push((i, p.phase, p.figures, p.violated))
    });
    out
}

#[test]
fn a_limb_clearance_refuses_a_thigh_that_grazes_the_step_and_lets_feet_stand() {
    // The shipped step plan of seed 1 of docs/physics/ (module 129 pitches the body with a front
    // thigh 3.1 mm above the step's edge) is accepted without a clearance and refused with 5 mm.
    let step = [Step {
        at: 0.508,
        rise: 0.127,
        run: None,
    }];
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../docs/physics/plans/step-5in-1.json"),
    )
    .expect("plan");
    let doc: serde_json::Value = serde_json::from_str(&text).expect("json");
    let ids: Vec<u16> = doc["plan"]
        .as_array()
        .expect("plan")
        .iter()
        .map(|v| v.as_u64().expect("id") as u16)
        .collect();
    let mut cfg = SimConfig::with_goal(0.65);
    cfg.feet_goal.on_top_tread = true;
    let free = sim(cfg, &step).evaluate(&plan(&ids));
    assert!(free.reached, "{free:?}");
    cfg.limb_clearance = 0.005;
    let e = sim(cfg, &step).evaluate(&plan(&ids));
    let stop = e.stop.expect("refused");
    assert_eq!(stop.constraint, Constraint::TerrainInterference);
    assert_eq!(stop.module_index, 128, "module #129: {}", stop.detail);
    assert!(
        stop.detail.contains("thigh") && stop.detail.contains("needs 0.0050 m"),
        "{}",
        stop.detail
    );
    // Standing and moving the body on flat ground with 15 mm of clearance.
    let mut flat = SimConfig::with_goal(0.6096);
    flat.limb_clearance = 0.015;
    let walk = sim(flat, &[]);
    assert!(walk.evaluate(&plan(&[1, 1, 1, 2])).stop.is_none());
}

#[test]
fn sums_of_increments_reach_a_goal_they_equal() {
    // 3 x 0.0254 sums to 0.07619999999999999 in binary floating point.
    let s = sim(SimConfig::with_goal(0.0762), &[]);
    let e = s.evaluate(&plan(&[1, 1, 1]));
    assert!(e.reached, "{e:?}");
    assert_eq!(e.executed, 3);
}

#[test]
fn the_body_past_the_line_is_not_a_climb_while_the_feet_are_below() {
    // A low step just ahead: the body's centre passes the line after one module, the feet are
    // still on the ground below.
    let steps = [Step {
        at: 0.25,
        rise: 0.02,
        run: None,
    }];
    let mut cfg = SimConfig::with_goal(0.0254);
    assert!(sim(cfg, &steps).evaluate(&plan(&[1])).reached);
    cfg.feet_goal = FeetGoal {
        past_x: None,
        on_top_tread: true,
    };
    let e = sim(cfg, &steps).evaluate(&plan(&[1]));
    assert!(!e.reached, "{e:?}");
    cfg.feet_goal = FeetGoal {
        past_x: Some(0.0),
        on_top_tread: false,
    };
    // The rear feet stand at x = -0.1016: not past 0.
    assert!(!sim(cfg, &steps).evaluate(&plan(&[1])).reached);
}

#[test]
fn a_step_cannot_begin_where_its_foot_cannot_even_be_lifted() {
    // Issue 10's pair on the walk: the same foot lifted, and stepped.
    let s = walk();
    let lifted = stop_of(&s, &[2, 4, 6, 14, 14, 205]);
    let stepped = stop_of(&s, &[2, 4, 6, 14, 14, 202]);
    assert_eq!(lifted, Some((Constraint::StaticStability, 5)));
    assert_eq!(stepped, lifted);
    let last = probes(&s, &[2, 4, 6, 14, 14, 202]).pop().expect("probes");
    assert!(last.3, "the last probe is the violating pose");
    assert!(last.2.com_margin_m < 0.005, "{:?}", last.2);
}

#[test]
fn a_step_reports_lift_swing_place_and_end() {
    let s = walk();
    let p = probes(&s, &[4, 4, 101]);
    let phases: Vec<Phase> = p.iter().filter(|x| x.0 == 2).map(|x| x.1).collect();
    assert_eq!(
        phases,
        [Phase::Lift, Phase::Swing, Phase::Place, Phase::End]
    );
    let lift = p.iter().find(|x| x.1 == Phase::Lift).expect("lift").2;
    let end = p.last().expect("end").2;
    assert!(
        lift.com_margin_m < end.com_margin_m,
        "three legs hold less well than four"
    );
}

#[test]
fn the_swing_is_checked_on_its_way_not_only_at_its_end() {
    // A wall ahead of the front feet, higher than the legs can lift a foot over: stepping over
    // it would end on the tread behind it, but the foot cannot swing that high.
    let steps = [Step {
        at: 0.110,
        rise: 0.14,
        run: Some(0.008),
    }];
    let s = sim(SimConfig::with_goal(1.0), &steps);
    let e = s.evaluate(&plan(&[4, 4, 101]));
    let stop = e.stop.expect("the swing fails");
    assert_eq!(stop.module_index, 2);
    assert!(stop.detail.contains("swings"), "{}", stop.detail);
}

#[test]
fn a_foothold_keeps_the_feet_radius_from_a_treads_edge() {
    // A drop 4 mm beyond where limb 1's step lands (the foot's radius is 8 mm): the foot's
    // sphere meets nothing, but its contact point would be on the edge.
    let tip_x = 0.1016 + 0.0254;
    let steps = [Step {
        at: tip_x + 0.004,
        rise: -0.03,
        run: None,
    }];
    let s = sim(SimConfig::with_goal(1.0), &steps);
    let stop = s.evaluate(&plan(&[4, 4, 101])).stop.expect("refused");
    assert_eq!(stop.constraint, Constraint::TerrainInterference);
    assert!(stop.detail.contains("edge"), "{}", stop.detail);
    // 10 mm from the edge is enough, before a drop or a riser.
    for rise in [-0.03, 0.03] {
        let steps = [Step {
            at: tip_x + 0.010,
            rise,
            run: None,
        }];
        assert_eq!(
            stop_of(&sim(SimConfig::with_goal(1.0), &steps), &[4, 4, 101]),
            None
        );
    }
    let steps = [Step {
        at: tip_x + 0.010,
        rise: 0.03,
        run: None,
    }];
    assert_eq!(
        stop_of(&sim(SimConfig::with_goal(1.0), &steps), &[4, 4, 101]),
        None
    );
}

#[test]
fn the_body_keeps_its_clearance_from_the_terrain() {
    // Lowering the body: each module 1 in; the body's underside starts 4 in up.
    let mut cfg = SimConfig::with_goal(1.0);
    cfg.body_clearance = 0.0;
    let close = stop_of(&sim(cfg, &[]), &[6, 6, 6]);
    cfg.body_clearance = 0.03;
    let far = stop_of(&sim(cfg, &[]), &[6, 6, 6]);
    assert_eq!(close, None);
    assert_eq!(far, Some((Constraint::TerrainInterference, 2)));
}

#[test]
fn feet_only_push_on_issue_10s_plan() {
    // Accepted before with limb 1 pulling at -1.04 N (minimum-norm forces).
    let s = walk();
    for (_, _, f, violated) in probes(&s, &[4, 301, 3, 2, 4, 101, 2, 2, 2]) {
        if !violated {
            assert!(f.min_contact_force_n >= 0.0, "{f:?}");
            assert!(f.max_torque_ratio <= 1.0, "{f:?}");
        }
    }
}

#[test]
fn lifting_the_body_costs_at_least_its_potential_energy() {
    let s = walk();
    let e = s.evaluate(&plan(&[5]));
    let robot = RobotModel::paper();
    let (c0, _) = s.centre_of_mass(s.start());
    let out = s.run(&plan(&[5]), |_, _| {});
    let (c1, _) = s.centre_of_mass(&out.state);
    let potential = robot.mass() * 9.81 * (c1.z - c0.z);
    assert!(potential > 0.9, "{potential}");
    assert!(
        e.energy >= potential + 0.2 - 1e-9,
        "{} J for {} J of potential energy",
        e.energy,
        potential
    );
}

#[test]
fn recharge_gives_back_what_a_small_battery_needs() {
    let mut robot = RobotModel::paper();
    robot.equipment.solar_arrays = true;
    let mut cfg = SimConfig::with_goal(1.0);
    cfg.energy.budget = 2.5;
    let s = Simulator::new(robot, cfg, &[], &Inventory::paper()).expect("start");
    let walk = [1, 1, 5, 6, 5, 6];
    assert_eq!(
        s.evaluate(&plan(&walk)).stop.map(|s| s.constraint),
        Some(Constraint::Power)
    );
    let e = s.evaluate(&plan(&[1, 1, 5, 921, 6, 921, 5, 921, 6]));
    assert_eq!(e.stop, None, "{e:?}");
}

/// The 5 in step's terrain.
const STEP: [Step; 1] = [Step {
    at: 0.508,
    rise: 0.127,
    run: None,
}];

/// Modules the monotonicity properties draw plans from (the crawl's body move weighted).
const GENES: [u16; 20] = [
    1, 1, 1, 2, 3, 4, 5, 6, 13, 14, 101, 201, 301, 401, 105, 106, 110, 210, 310, 410,
];

fn step_cfg(tolerance: f64) -> SimConfig {
    let mut cfg = SimConfig::with_goal(0.65);
    cfg.contact_tolerance = tolerance;
    cfg
}

fn step_sim(tolerance: f64) -> Simulator {
    sim(step_cfg(tolerance), &STEP)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// A larger contact tolerance never stops a plan earlier.
    #[test]
    fn acceptance_is_monotonic_in_the_contact_tolerance(
        ids in proptest::collection::vec(prop::sample::select(&GENES[..]), 1..80),
        a in 0.0f64..0.004,
        b in 0.0f64..0.004,
    ) {
        let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
        let p = plan(&ids);
        let at_lo = step_sim(lo).evaluate(&p);
        let at_hi = step_sim(hi).evaluate(&p);
        prop_assert!(at_lo.executed <= at_hi.executed, "{} then {}", at_lo.executed, at_hi.executed);
    }

    /// A plan accepted with a larger limb clearance is accepted (at least as far) with a smaller.
    #[test]
    fn acceptance_is_monotonic_in_the_limb_clearance(
        ids in proptest::collection::vec(prop::sample::select(&GENES[..]), 1..80),
        a in 0.0f64..0.02,
        b in 0.0f64..0.02,
    ) {
        let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
        let p = plan(&ids);
        let with = |c: f64| {
            let mut cfg = step_cfg(0.001);
            cfg.limb_clearance = c;
            sim(cfg, &STEP).evaluate(&p)
        };
        let (at_lo, at_hi) = (with(lo), with(hi));
        prop_assert!(at_hi.executed <= at_lo.executed, "{} then {}", at_lo.executed, at_hi.executed);
    }

    /// Every pose the simulator accepts has feet that push, torques within limits and the centre
    /// of mass inside the support polygon with the margin.
    #[test]
    fn every_accepted_pose_is_sound(
        ids in proptest::collection::vec(prop::sample::select(vec![1u16, 2, 3, 4, 5, 6, 13, 14, 101, 201, 301, 401, 102, 202, 105, 106, 110, 210, 310, 410]), 1..60),
    ) {
        let s = step_sim(0.001);
        for (_, phase, f, violated) in probes(&s, &ids) {
            if violated {
                continue;
            }
            prop_assert!(f.min_contact_force_n >= 0.0, "{phase:?} {f:?}");
            prop_assert!(f.max_torque_ratio <= 1.0, "{phase:?} {f:?}");
            prop_assert!(f.com_margin_m >= 0.005, "{phase:?} {f:?}");
            prop_assert!(f.body_clearance_m >= 0.005, "{phase:?} {f:?}");
        }
    }
}
