//! A fixed workload for instruction-counting profilers (this VM has no hardware counters, and
//! wall time moves by 20% between runs): plans near a shipped plan, as a search's children are
//! (a prefix of the shipped plan, up to two genes of it changed, up to 40 genes of the filtered
//! inventory after it; ChaCha8, seed 7), each simulated from the start. Prints the modules
//! executed, a fingerprint of every evaluation's fitness and energy bits (both the same for two
//! builds that simulate alike, bit for bit) and the wall time.
//!
//! Run: `cargo bench -p selfplan-coordinator --bench workload --no-run`, then
//! `N=300 valgrind --tool=callgrind target/release/deps/workload-*` (`SC` names the scenario,
//! default `step-5in`, which needs `plans/SC.json`; `N` the plans, default 300). With
//! `PLANS=FILE` the plans are FILE's lines instead (module ids separated by spaces, as a search
//! evaluated them, as the `record_plans` bench writes them), so two builds can be measured on
//! what one build's search asked. This file builds at the reference commit too (the speed
//! checks' `d6c9b02`): copied into its tree, it measures the old simulator on the same plans
//! (`docs/speed/search-plans.sh`).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use selfplan_coordinator::{Scenario, prepare};
use selfplan_proto::ModuleId;
use std::path::PathBuf;
use std::time::Instant;

fn fail(msg: impl std::fmt::Display) -> ! {
    eprintln!("bench: {msg}");
    std::process::exit(2)
}

fn main() {
    let name = std::env::var("SC").unwrap_or_else(|_| "step-5in".into());
    let n: usize = std::env::var("N")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(300);
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let sc = Scenario::load(&root.join("scenarios").join(format!("{name}.toml")))
        .unwrap_or_else(|e| fail(format!("{e:#}")));
    let p = prepare(sc).unwrap_or_else(|e| fail(format!("{e:#}")));
    let file = root.join("plans").join(format!("{name}.json"));
    let text =
        std::fs::read_to_string(&file).unwrap_or_else(|e| fail(format!("{}: {e}", file.display())));
    let v: serde_json::Value =
        serde_json::from_str(&text).unwrap_or_else(|e| fail(format!("{}: {e}", file.display())));
    let shipped: Vec<ModuleId> = v["plan"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|x| x.as_u64().and_then(|x| u16::try_from(x).ok()))
        .map(ModuleId)
        .collect();
    if shipped.is_empty() || p.genes.is_empty() {
        fail(format!("{}: no plan, or no genes", file.display()));
    }
    let plans = match std::env::var_os("PLANS") {
        Some(f) => read_plans(&PathBuf::from(f), n),
        None => near_plans(&shipped, &p.genes, n),
    };
    let t = Instant::now();
    let (mut modules, mut print) = (0u64, 0xcbf2_9ce4_8422_2325u64);
    for plan in &plans {
        let e = p.sim.evaluate(plan);
        modules += u64::from(e.executed);
        // FNV-1a over the bits that must not move.
        for word in [
            e.fitness.to_bits(),
            e.energy.to_bits(),
            u64::from(e.executed),
        ] {
            print = (print ^ word).wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    println!(
        "{name}: {} plans, {modules} modules executed, fingerprint {print:016x}, {:.3} s",
        plans.len(),
        t.elapsed().as_secs_f64()
    );
}

/// `n` plans near `shipped`, as a search's children are (see the module's comment).
fn near_plans(shipped: &[ModuleId], genes: &[ModuleId], n: usize) -> Vec<Vec<ModuleId>> {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    (0..n)
        .map(|_| {
            let cut = rng.random_range(0..shipped.len());
            let mut plan = shipped[..cut].to_vec();
            for _ in 0..rng.random_range(0..3) {
                if !plan.is_empty() {
                    let i = rng.random_range(0..plan.len());
                    plan[i] = genes[rng.random_range(0..genes.len())];
                }
            }
            for _ in 0..rng.random_range(0..40) {
                plan.push(genes[rng.random_range(0..genes.len())]);
            }
            plan
        })
        .collect()
}

/// The first `n` plans of `file`, a line each (module ids separated by spaces).
fn read_plans(file: &std::path::Path, n: usize) -> Vec<Vec<ModuleId>> {
    let text =
        std::fs::read_to_string(file).unwrap_or_else(|e| fail(format!("{}: {e}", file.display())));
    text.lines()
        .take(n)
        .enumerate()
        .map(|(i, line)| {
            line.split_whitespace()
                .map(|w| {
                    w.parse().map(ModuleId).unwrap_or_else(|e| {
                        fail(format!("{}:{}: {w:?}: {e}", file.display(), i + 1))
                    })
                })
                .collect()
        })
        .collect()
}
