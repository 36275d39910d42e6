//! Benchmark of issue 2: the 5 in step over seeds 1..=N (env `BENCH_SEEDS`, default 10) within
//! the paper's budget, and the simulator's throughput in modules per second on one core.
//! Run: `cargo bench -p selfplan-coordinator --bench step` (`BENCH_FULL=1`: no incremental
//! evaluation). Prints Markdown for BENCHMARKS.md.

mod common;
use common::median;
use selfplan_coordinator::{Scenario, ThreadedEvaluator, apply_filters};
use selfplan_island::{BatchEvaluator, Control, SearchSpec, run_search};
use selfplan_proto::Inventory;
use selfplan_sim::{IncrementalSpec, Simulator};
use std::path::Path;
use std::time::Instant;

fn main() {
    let seeds: u64 = std::env::var("BENCH_SEEDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(10);
    let scenario =
        std::env::var("BENCH_SCENARIO").unwrap_or_else(|_| "scenarios/step-5in.toml".into());
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(&scenario);
    let sc = match Scenario::load(&path) {
        Ok(sc) => sc,
        Err(e) => {
            eprintln!("bench: {e}");
            std::process::exit(2);
        }
    };
    let inv = Inventory::paper();
    let report = apply_filters(&inv, &sc.task, &sc.robot);
    let sim = match Simulator::with_terrain(sc.robot.clone(), sc.sim, &sc.terrain(), &inv) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("bench: {e}");
            std::process::exit(2);
        }
    };
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    // BENCH_FULL=1: every plan simulated from the start (`--full-simulation`).
    let incremental = IncrementalSpec {
        enabled: std::env::var("BENCH_FULL").is_err(),
        ..IncrementalSpec::default()
    };
    println!(
        "| seed | reached | evaluations | generations | wall s | plan executed | approach | climb |"
    );
    println!("|---:|:---:|---:|---:|---:|---:|---:|---:|");
    let (mut evals, mut walls, mut ok) = (Vec::new(), Vec::new(), 0);
    let mut last_islands = Vec::new();
    for seed in 1..=seeds {
        let migration = match sc.islands.policy(sc.islands.count) {
            Ok(m) => m,
            Err((k, v, why)) => {
                eprintln!("bench: {k} = {v}: {why}");
                std::process::exit(2);
            }
        };
        let spec = SearchSpec {
            seed,
            islands: sc.islands.count,
            ga: sc.ga,
            stop: sc.stop,
            migration,
            genes: report.reduced.ids(),
            warm: Vec::new(),
            strategies: sc.islands.strategies.clone(),
        };
        let t0 = Instant::now();
        let mut ev = ThreadedEvaluator::new(&sim, threads, incremental);
        let Ok(r) = run_search(&spec, &mut ev, &mut |_| Control::Continue) else {
            eprintln!("bench: bad GA settings");
            std::process::exit(2);
        };
        let wall = t0.elapsed().as_secs_f64();
        let Some(best) = r.best.clone() else { continue };
        let verified = sim.evaluate(&best.plan) == best.eval;
        let reached = best.eval.reached && verified;
        if reached {
            ok += 1;
            evals.push(r.evaluations as f64);
            walls.push(wall);
        }
        // The approach ends with the first module after which a foot stands above the ground.
        let mut approach = None;
        sim.run(&best.plan, |i, st| {
            if approach.is_none() && st.limbs.iter().any(|l| l.contact && l.foothold.z > 1e-9) {
                approach = Some(i);
            }
        });
        let approach = approach.unwrap_or(best.eval.executed as usize);
        println!(
            "| {seed} | {} | {} | {} | {wall:.1} | {} | {approach} | {} |",
            if reached { "yes" } else { "no" },
            r.evaluations,
            r.generations,
            best.eval.executed,
            best.eval.executed as usize - approach
        );
        last_islands = r.islands;
    }
    println!();
    let worst = |v: &[f64]| v.iter().copied().fold(f64::NAN, f64::max);
    println!(
        "{}: {ok}/{seeds} seeds reached and verified; to the first successful plan: median {:.0} evaluations, {:.1} s wall on {threads} threads; worst {:.0} evaluations, {:.1} s",
        sc.name,
        median(&mut evals),
        median(&mut walls),
        worst(&evals),
        worst(&walls)
    );
    // Throughput on one core: re-simulate the last run's final populations for about 3 s.
    let plans: Vec<_> = last_islands
        .iter()
        .flat_map(|i| i.members().iter().map(|m| m.plan.clone()))
        .collect();
    // Every plan from the start: the simulator's own speed.
    let full = IncrementalSpec {
        enabled: false,
        ..IncrementalSpec::default()
    };
    let mut ev = ThreadedEvaluator::new(&sim, 1, full);
    let t0 = Instant::now();
    let mut rounds = 0;
    while t0.elapsed().as_secs_f64() < 3.0 && !plans.is_empty() {
        ev.evaluate_batch(&plans);
        rounds += 1;
    }
    let secs = t0.elapsed().as_secs_f64();
    println!(
        "simulator throughput: {:.0} modules/s on one core ({} plans x {rounds} rounds, {:.1} modules a plan)",
        ev.modules as f64 / secs,
        plans.len(),
        ev.modules as f64 / (plans.len().max(1) * rounds.max(1)) as f64
    );
}
