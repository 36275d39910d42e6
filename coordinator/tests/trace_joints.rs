//! The trace's `joints` are the pose the simulator checked: forward kinematics of every traced
//! limb's hip yaw, hip pitch and knee, with the traced body pose, puts each tip where the trace's
//! `feet` say (a leg's foot sphere centre one radius above its contact point), on every line of
//! every shipped plan; and the angles lie within the robot file's joint ranges.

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
