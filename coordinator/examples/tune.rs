//! Tuning probe: runs the in-process island search on the step with settings from the
//! environment, prints one line per run. Not part of the product.
use selfplan_coordinator::ThreadedEvaluator;
use selfplan_island::*;
use selfplan_proto::{Inventory, ModuleId};
use selfplan_sim::*;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let env = |k: &str, d: f64| {
        std::env::var(k)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(d)
    };
    let seed: u64 = args.get(1).map_or(1, |s| s.parse().unwrap_or(1));
    let rise = env("RISE", 0.127);
    let mut robot = RobotModel::paper();
    robot.limb_model.hip_yaw.min = -env("YAW", 1.2);
    robot.limb_model.hip_yaw.max = env("YAW", 1.2);
    let at = env("AT", 0.508);
    let mut cfg = SimConfig::with_goal(env("GOALX", 0.65));
    cfg.stability_margin = env("MARGIN", 0.005);
    cfg.fitness.feet_share = env("FEET", 0.8);
    cfg.fitness.laggard_share = env("LAG", 0.5);
    cfg.increments.limb_translation = env("LIMBX", 0.0254);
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
    let genes: Vec<ModuleId> = genes.into_iter().map(ModuleId).collect();
    let islands = env("ISLANDS", 1.0) as u32;
    let ga = GaParams {
        population: env("POP", 40.0) as usize,
        tournament: env("TOUR", 3.0) as usize,
        mutation_rate: env("MUT", 0.5),
        insert_rate: env("INS", 0.2),
        delete_rate: env("DEL", 0.2),
        tail_mean: env("TAIL", 8.0),
        ..GaParams::default()
    };
    let stop = StopRules {
        max_generations: Some(env("GENS", 8000.0) as u64),
        ..StopRules::default()
    };
    let migration = MigrationPolicy {
        interval: env("MIGINT", 20.0) as u64,
        count: env("MIGN", 2.0) as usize,
        ..MigrationPolicy::default()
    };
    let spec = SearchSpec {
        seed,
        islands,
        ga,
        stop,
        migration,
        genes,
    };
    let mut ev = ThreadedEvaluator::new(&sim, env("THREADS", 1.0) as usize);
    let t0 = std::time::Instant::now();
    let r = run_search(&spec, &mut ev, &mut |_| Control::Continue).expect("search");
    for i in &r.islands {
        let b = i.best().expect("b");
        eprintln!(
            "island {} best {:.3} exec {} stall {} last-improvement gen {:?} improvements {}",
            i.id(),
            b.eval.fitness,
            b.eval.executed,
            i.stall(),
            i.improvements().last().map(|x| x.generation),
            i.improvements().len()
        );
    }
    let b = r.best.expect("best");
    println!(
        "seed {seed}: {:?} gen {} evals {} best {:.3} exec {} reached {} t {:.1}s",
        r.reason,
        r.generations,
        r.evaluations,
        b.eval.fitness,
        b.eval.executed,
        b.eval.reached,
        t0.elapsed().as_secs_f64()
    );
}
