//! Scratch: beam search over plans to see whether the model allows progress.
use selfplan_proto::{Inventory, ModuleId};
use selfplan_sim::*;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let rise: f64 = args.get(1).map_or(0.0, |s| s.parse().unwrap_or(0.0));
    let width: usize = args.get(2).map_or(100, |s| s.parse().unwrap_or(100));
    let depth: usize = args.get(3).map_or(60, |s| s.parse().unwrap_or(60));
    let robot = RobotModel::paper();
    let at = 0.5;
    let mut cfg = SimConfig::with_goal(at + 0.15);
    cfg.start.x = 0.0;
    let sim = Simulator::new(
        robot,
        cfg,
        &[Step {
            at,
            rise,
            run: None,
        }],
        &Inventory::paper(),
    )
    .expect("sim");
    let mut genes: Vec<u16> = vec![1, 2, 3, 4, 5, 6, 13, 14];
    for n in 1..=4u16 {
        for k in [1, 2, 5, 6, 10] {
            genes.push(n * 100 + k);
        }
    }
    let mut beam: Vec<(Vec<u16>, f64)> = vec![(vec![], 0.0)];
    for d in 0..depth {
        let mut next = Vec::new();
        for (p, _) in &beam {
            for &g in &genes {
                let mut q = p.clone();
                q.push(g);
                let plan: Vec<ModuleId> = q.iter().map(|&x| ModuleId(x)).collect();
                let e = sim.evaluate(&plan);
                if e.executed as usize == q.len() {
                    next.push((q, e.fitness + if e.reached { 0.0 } else { 0.0 }));
                    if e.reached {
                        println!(
                            "REACHED at depth {d}: {:?}",
                            plan.iter().map(|m| m.0).collect::<Vec<_>>()
                        );
                        return;
                    }
                }
            }
        }
        next.sort_by(|a, b| b.1.total_cmp(&a.1));
        next.dedup_by(|a, b| (a.1 - b.1).abs() < 1e-9);
        next.truncate(width);
        if next.is_empty() {
            println!("dead end at {d}");
            return;
        }
        beam = next;
        if d % 10 == 9 {
            println!("depth {} best {:.3} {:?}", d + 1, beam[0].1, beam[0].0);
        }
    }
}
