//! The plans a search asks for, written a line each (module ids separated by spaces) for the
//! `workload` bench's `PLANS`: the scenario's islands in process, seed 1, `EVALS` evaluations
//! (default 20,000), not stopping at the goal, every plan simulated from the start: the run
//! `speed-sim` times. The plans depend on this build's simulator (its fitness bits steer the
//! search), so two builds are compared on the plans one of them recorded. Its scenario loading
//! repeats the workload bench's on purpose: that file stays self-contained, to build at the
//! reference too.
//!
//! Run: `cargo bench -p selfplan-coordinator --bench record_plans --features process,pictures
//! --no-run`, then `SC=step-5in OUT=plans.txt target/release/deps/record_plans-*`.

use selfplan_coordinator::{Scenario, prepare};
use selfplan_proto::ModuleId;
use std::path::PathBuf;

fn fail(msg: impl std::fmt::Display) -> ! {
    eprintln!("bench: {msg}");
    std::process::exit(2)
}

fn main() {
    let name = std::env::var("SC").unwrap_or_else(|_| "step-5in".into());
    let out = std::env::var_os("OUT").unwrap_or_else(|| fail("OUT: give the file to write"));
    let evals = std::env::var("EVALS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20_000);
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let sc = Scenario::load(&root.join("scenarios").join(format!("{name}.toml")))
        .unwrap_or_else(|e| fail(format!("{e:#}")));
    let p = prepare(sc).unwrap_or_else(|e| fail(format!("{e:#}")));
    let asked = record_plans(&p, evals);
    write_plans(&PathBuf::from(&out), &asked);
    println!("{name}: {} plans asked in {evals} evaluations", asked.len());
}

/// The plans a search of `p` asks for: its scenario's islands in process, seed 1, up to `evals`
/// evaluations without stopping at the goal, every plan simulated from the start.
fn record_plans(p: &selfplan_coordinator::Prepared, evals: u64) -> Vec<Vec<ModuleId>> {
    use selfplan_island::search::{BatchEvaluator, Control, run_search};
    struct Recorder<'a> {
        sim: &'a selfplan_sim::sim::Simulator,
        asked: Vec<Vec<ModuleId>>,
    }
    impl BatchEvaluator for Recorder<'_> {
        fn evaluate_batch(
            &mut self,
            plans: &[selfplan_proto::Plan],
        ) -> Vec<selfplan_proto::Evaluation> {
            self.asked.extend(plans.iter().cloned());
            plans.iter().map(|plan| self.sim.evaluate(plan)).collect()
        }
    }
    let flags = selfplan_coordinator::SearchFlags {
        in_process: true,
        threads: Some(1),
        full_simulation: true,
        ..Default::default()
    };
    let plan = selfplan_coordinator::resolve(&flags, &p.sc, None)
        .unwrap_or_else(|e| fail(format!("{e:#}")));
    let spec = selfplan_island::SearchSpec {
        seed: 1,
        islands: plan.islands,
        ga: p.sc.ga,
        stop: selfplan_island::StopRules {
            max_evaluations: Some(evals),
            stop_on_goal: false,
            ..p.sc.stop
        },
        migration: plan.migration.clone(),
        genes: p.genes.clone(),
        warm: p.warm.clone(),
        strategies: p.sc.islands.strategies.clone(),
    };
    let mut rec = Recorder {
        sim: &p.sim,
        asked: Vec::new(),
    };
    run_search(&spec, &mut rec, &mut |_| Control::Continue)
        .unwrap_or_else(|e| fail(format!("search: {e}")));
    rec.asked
}

/// `plans` into `file`, a line each ([`read_plans`] reads them back).
fn write_plans(file: &std::path::Path, plans: &[Vec<ModuleId>]) {
    let mut text = String::new();
    for plan in plans {
        let ids: Vec<String> = plan.iter().map(|m| m.0.to_string()).collect();
        text.push_str(&ids.join(" "));
        text.push('\n');
    }
    std::fs::write(file, text).unwrap_or_else(|e| fail(format!("{}: {e}", file.display())));
}
