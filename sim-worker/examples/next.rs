//! Scratch: which single modules extend a prefix, and why the others fail.
use selfplan_proto::{Inventory, ModuleId};
use selfplan_sim::*;
fn main() {
    let robot = RobotModel::paper();

    let at = 0.508;
    let mut cfg = SimConfig::with_goal(at + 0.15);
    cfg.start.x = 0.0;
    let sim = Simulator::new(
        robot,
        cfg,
        &[Step {
            at,
            rise: 0.127,
            run: None,
        }],
        &Inventory::paper(),
    )
    .expect("sim");
    let prefix: Vec<ModuleId> = std::env::args()
        .skip(1)
        .map(|a| ModuleId(a.parse().expect("id")))
        .collect();
    let base = sim.evaluate(&prefix);
    println!("base fitness {:.3} exec {}", base.fitness, base.executed);
    let out = sim.run(&prefix, |_, _| {});
    for l in &out.state.limbs {
        println!(
            "tip {:.3} {:.3} {:.3} contact {} q {:.2?}",
            l.tip.x, l.tip.y, l.tip.z, l.contact, l.pose.q
        );
    }
    println!("body {:.3?}", out.state.body_pos.as_slice());
    let mut genes: Vec<u16> = vec![1, 2, 3, 4, 5, 6, 13, 14];
    for n in 1..=4u16 {
        for k in [1, 2, 5, 6, 10] {
            genes.push(n * 100 + k);
        }
    }
    for g in genes {
        let mut p = prefix.clone();
        p.push(ModuleId(g));
        let e = sim.evaluate(&p);
        println!(
            "{g:03}: {:+.3} {}",
            e.fitness - base.fitness,
            e.stop.map_or("ok".to_string(), |s| format!(
                "{} {}",
                s.constraint, s.detail
            ))
        );
    }
}
