//! The simulator's speed on one core, in modules applied per second: the shipped plans of the
//! step, the stairs, the walk, the block (boxes), the rocks and the DEM (elevation maps), and 200 children of each (a gene replaced near where the
//! plan's first modules end, as the GA's children are), every plan simulated from the start.
//! The corpus is fixed (ChaCha8, seed 13), so a run of this bench at another commit measures
//! the same plans under that commit's code: `BENCHMARKS.md` keeps both figures of one run.
//!
//! Run: `cargo bench -p selfplan-coordinator --bench simulator` (`BENCH_SECONDS`, default 5,
//! per scenario). Prints one Markdown row per scenario, with a digest of every plan's outcome
//! (fitness, energy, distance and the final figures, bit for bit, FNV-1a): two commits whose
//! digests agree simulate the corpus to the same bits.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use selfplan_coordinator::Scenario;
use selfplan_proto::{Inventory, ModuleId};
use selfplan_sim::{Resume, Simulator};
use std::path::{Path, PathBuf};
use std::time::Instant;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn plan_of(file: &str) -> Vec<ModuleId> {
    let text = std::fs::read_to_string(root().join(file)).unwrap_or_else(|e| {
        eprintln!("bench: {file}: {e}");
        std::process::exit(2);
    });
    let v: serde_json::Value = serde_json::from_str(&text).unwrap_or_else(|e| {
        eprintln!("bench: {file}: {e}");
        std::process::exit(2);
    });
    v["plan"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|x| x.as_u64().and_then(|x| u16::try_from(x).ok()))
        .map(ModuleId)
        .collect()
}

fn main() {
    let seconds: f64 = std::env::var("BENCH_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(5.0);
    println!("| scenario | plans | modules a plan | modules/s (one core) | outcome digest |");
    println!("|---|---:|---:|---:|---|");
    for (scenario, plan) in [
        ("scenarios/step-5in.toml", "plans/step-5in.json"),
        ("scenarios/stairs-4x4in.toml", "plans/stairs-4x4in.json"),
        ("scenarios/walk-24in.toml", "plans/walk-24in.json"),
        ("scenarios/block.toml", "plans/block.json"),
        ("scenarios/rocks.toml", "plans/rocks.json"),
        ("scenarios/dem.toml", "plans/dem.json"),
    ] {
        let sc = Scenario::load(&root().join(scenario)).unwrap_or_else(|e| {
            eprintln!("bench: {e}");
            std::process::exit(2);
        });
        let sim =
            Simulator::with_terrain(sc.robot.clone(), sc.sim, &sc.terrain(), &Inventory::paper())
                .unwrap_or_else(|e| {
                    eprintln!("bench: {e}");
                    std::process::exit(2);
                });
        let base = plan_of(plan);
        let mut genes = base.clone();
        genes.sort_unstable();
        genes.dedup();
        let mut rng = ChaCha8Rng::seed_from_u64(13);
        let mut corpus = vec![base.clone()];
        let executed = sim.evaluate(&base).executed as usize;
        for _ in 0..200 {
            let mut child = base.clone();
            let at = rng.random_range(0..executed.max(1));
            child[at] = genes[rng.random_range(0..genes.len())];
            corpus.push(child);
        }
        let digest = corpus.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, p| {
            let (out, _) = sim.run_from(Resume::Start, p, &mut |_, _| {}, &mut |_, _| {});
            let e = &out.evaluation;
            let f = &out.state.figures;
            [
                e.fitness.to_bits(),
                e.energy.to_bits(),
                e.distance.to_bits(),
                u64::from(e.executed),
                u64::from(e.reached),
                f.com_margin_m.to_bits(),
                f.min_contact_force_n.to_bits(),
                f.max_torque_ratio.to_bits(),
                f.body_clearance_m.to_bits(),
            ]
            .iter()
            .flat_map(|w| w.to_le_bytes())
            .chain(e.stop.iter().flat_map(|s| s.detail.bytes()))
            .fold(h, |h, b| (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3))
        });
        let t0 = Instant::now();
        let (mut modules, mut rounds) = (0u64, 0u64);
        while t0.elapsed().as_secs_f64() < seconds {
            for p in &corpus {
                let (_, applied) = sim.run_from(Resume::Start, p, &mut |_, _| {}, &mut |_, _| {});
                modules += applied;
            }
            rounds += 1;
        }
        let secs = t0.elapsed().as_secs_f64();
        println!(
            "| {} | {} | {:.1} | {:.0} | {digest:016x} |",
            sc.name,
            corpus.len(),
            modules as f64 / (rounds as f64 * corpus.len() as f64),
            modules as f64 / secs
        );
    }
}
