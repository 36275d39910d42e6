//! Scratch probe.
use selfplan_proto::{Inventory, ModuleId};
use selfplan_sim::*;
fn main() {
    let robot = RobotModel::paper();
    let mut cfg = SimConfig::with_goal(0.6);
    cfg.start.x = 0.0;
    let steps = [Step {
        at: 0.45,
        rise: 0.127,
        run: None,
    }];
    let sim = Simulator::new(robot, cfg, &steps, &Inventory::paper()).expect("sim");
    let st = sim.start();
    for l in &st.limbs {
        println!("tip {:?} q {:?}", l.tip.as_slice(), l.pose.q);
    }
    let args: Vec<u16> = std::env::args()
        .skip(1)
        .map(|a| a.parse().expect("id"))
        .collect();
    let plan: Vec<ModuleId> = args.into_iter().map(ModuleId).collect();
    let out = sim.run(&plan, |i, s| {
        let (c, _) = sim.centre_of_mass(s);
        println!(
            "{i}: {} body {:.3} {:.3} E {:.2} com {:.4} {:.4} feet {:?}",
            plan[i],
            s.body_pos.x,
            s.body_pos.z,
            s.energy,
            c.x,
            c.y,
            s.limbs
                .iter()
                .map(|l| (l.tip.x * 1000.0).round() / 1000.0)
                .collect::<Vec<_>>()
        )
    });
    println!("{:?}", out.evaluation);
}
