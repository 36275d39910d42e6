//! The trace's `joints` are the pose the simulator checked: forward kinematics of every traced
//! limb's hip yaw, hip pitch and knee, with the traced body pose, puts each tip where the trace's
//! `feet` say (a leg's foot sphere centre one radius above its contact point), on every line of
//! every shipped plan; and the angles lie within the robot file's joint ranges. The MuJoCo
//! replay's joint targets between traced poses follow the simulator's swing paths.

use nalgebra::{UnitQuaternion, Vector3};
use selfplan_coordinator::formats::trace::trace_plan;
use selfplan_coordinator::{Scenario, build_sim, read_plan};
use selfplan_sim::LimbRole;
use selfplan_sim::kinematics::forward_limb;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("workspace")
        .to_path_buf()
}

#[test]
fn forward_kinematics_of_the_traced_joints_reproduces_the_traced_feet() {
    let mut lines_checked = 0;
    for stem in ["step-5in", "walk-24in", "stairs-4x4in", "walk-48in-solar"] {
        let sc = Scenario::load(&root().join(format!("scenarios/{stem}.toml"))).expect(stem);
        let plan = read_plan(&root().join(format!("plans/{stem}.json")), sc.inventory())
            .expect("plan")
            .ids;
        let sim = build_sim(&sc).expect("sim");
        let (lines, e) = trace_plan(&sim, &plan);
        assert!(e.reached, "{stem}: the shipped plan reaches its goal");
        let robot = sim.robot();
        let r = robot.limb_model.radius;
        for (n, l) in lines.iter().enumerate() {
            let b = &l.body;
            let pos = Vector3::new(b.x, b.y, b.z);
            let rot = UnitQuaternion::from_euler_angles(b.roll, b.pitch, b.yaw);
            assert_eq!(l.joints.len(), robot.limbs.len(), "{stem} line {n}");
            for ((j, f), m) in l.joints.iter().zip(&l.feet).zip(&robot.limbs) {
                assert_eq!((j.limb, f.limb), (m.id, m.id), "{stem} line {n}");
                let q = [j.hip_yaw, j.hip_pitch, j.knee];
                for (v, jm) in q.iter().zip(robot.limb_model.joints()) {
                    assert!(
                        (jm.min..=jm.max).contains(v),
                        "{stem} line {n} limb {}: {v} outside [{}, {}]",
                        m.id,
                        jm.min,
                        jm.max
                    );
                }
                let tip = forward_limb(&robot.limb_model, m, &pos, &rot, q).tip;
                let drop = if m.role == LimbRole::Leg { r } else { 0.0 };
                let want = Vector3::new(f.x, f.y, f.z + drop);
                assert!(
                    (tip - want).norm() < 1e-9,
                    "{stem} line {n} ({} of module {}) limb {}: FK {tip:?} against the trace's {want:?}",
                    l.phase,
                    l.module,
                    m.id
                );
            }
            lines_checked += 1;
        }
    }
    assert!(lines_checked > 1000, "{lines_checked} lines");
}

/// The distance from `p` to the polyline `pts`.
fn to_polyline(p: &Vector3<f64>, pts: &[Vector3<f64>]) -> f64 {
    pts.windows(2)
        .map(|w| {
            let d = w[1] - w[0];
            let t = if d.norm_squared() > 0.0 {
                ((p - w[0]).dot(&d) / d.norm_squared()).clamp(0.0, 1.0)
            } else {
                0.0
            };
            (p - (w[0] + d * t)).norm()
        })
        .fold(f64::INFINITY, f64::min)
}

/// The replay's joint targets between traced poses follow the simulator's own motion: on every
/// swing of the shipped step plan (the body still) the swinging tip stays on the traced path
/// through its waypoints, every other leg's tip stays where it stands, and the last target is
/// the traced pose's joints.
#[test]
fn the_replay_targets_follow_the_simulators_swing_paths() {
    use selfplan_coordinator::formats::physics::targets_between;
    let sc = Scenario::load(&root().join("scenarios/step-5in.toml")).expect("scenario");
    let plan = read_plan(&root().join("plans/step-5in.json"), sc.inventory())
        .expect("plan")
        .ids;
    let sim = build_sim(&sc).expect("sim");
    let (lines, _) = trace_plan(&sim, &plan);
    let robot = sim.robot();
    let r = robot.limb_model.radius;
    let mut swings = 0;
    for w in lines.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        let targets = targets_between(&sim, a, b);
        let last = targets.last().expect("a target");
        for (t, j) in last.iter().zip(&b.joints) {
            assert_eq!(*t, [j.hip_yaw, j.hip_pitch, j.knee]);
        }
        let Some(path) = &b.path else { continue };
        swings += 1;
        let pos = Vector3::new(b.body.x, b.body.y, b.body.z);
        let rot = UnitQuaternion::from_euler_angles(b.body.roll, b.body.pitch, b.body.yaw);
        let k = robot.limb_index(path.limb).expect("limb");
        let lift =
            |f: &selfplan_coordinator::formats::trace::FootPoint| Vector3::new(f.x, f.y, f.z + r);
        let mut pts = vec![lift(&a.feet[k])];
        pts.extend(
            path.waypoints
                .iter()
                .map(|p| Vector3::new(p[0], p[1], p[2] + r)),
        );
        for t in &targets {
            for (i, m) in robot.limbs.iter().enumerate() {
                let tip = forward_limb(&robot.limb_model, m, &pos, &rot, t[i]).tip;
                if i == k {
                    assert!(
                        to_polyline(&tip, &pts) < 1e-9,
                        "module {} off its path",
                        b.index
                    );
                } else if a.feet[i].contact {
                    assert!(
                        (tip - lift(&a.feet[i])).norm() < 1e-9,
                        "limb {} moved",
                        m.id
                    );
                }
            }
        }
    }
    assert!(swings > 50, "{swings} swings");
}
