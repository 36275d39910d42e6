//! The side view draws what the simulator computed: every limb's hip, knee and tip are the
//! simulated 3D pose projected on the x-z plane, not a knee rebuilt in the plane.

use selfplan_coordinator::pictures::side_view_of;
use selfplan_proto::{Inventory, ModuleId};
use selfplan_sim::{RobotModel, SimConfig, Simulator};

#[test]
fn side_view_knees_are_the_simulated_knees() {
    let sim = Simulator::new(
        RobotModel::paper(),
        SimConfig::with_goal(1.0),
        &[],
        &Inventory::paper(),
    )
    .expect("start");
    // Sway, then step limb 1 forward and sideways: its knee leaves the plane through hip and foot.
    let plan: Vec<ModuleId> = [4, 4, 101, 103, 1].into_iter().map(ModuleId).collect();
    let view = side_view_of(&sim, &plan, 1);
    let mut states = vec![sim.start().clone()];
    sim.run(&plan, |_, st| states.push(st.clone()));
    assert_eq!(view.frames.len(), states.len());
    for (f, st) in view.frames.iter().zip(&states) {
        for (leg, l) in f.legs.iter().zip(&st.limbs) {
            let p = &l.pose;
            assert_eq!(leg[0], (p.hip.x, p.hip.z));
            assert_eq!(leg[1], (p.knee.x, p.knee.z));
            assert_eq!(leg[2], (p.tip.x, p.tip.z));
        }
    }
    assert!(view.frames.last().expect("frames").label.contains("001"));
}
