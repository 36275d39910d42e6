//! Benchmark of issue 3, driving the release binaries as a user does:
//! 1. evaluation throughput of island and sim-worker processes over iceoryx2 against the same GA
//!    in one process with as many threads as workers (simulations per second, a fixed workload);
//! 2. 2, 4, 8 and 16 islands on this machine: throughput of each against the best of them;
//! 3. the 5 in step over seeds 1..=`BENCH_SEEDS` (default 10) with 4 islands and 2 workers.
//!
//! Run: `cargo build --release --workspace && cargo bench -p selfplan-coordinator --bench islands`
//! (`BENCH_PARTS=1,2,3` selects parts). Prints Markdown for BENCHMARKS.md.

mod common;
use common::median;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn selfplan() -> PathBuf {
    let p = root().join("target/release/selfplan");
    for name in ["selfplan", "selfplan-island", "selfplan-sim-worker"] {
        if !root().join("target/release").join(name).is_file() {
            eprintln!(
                "bench: target/release/{name} missing: run cargo build --release --workspace"
            );
            std::process::exit(2);
        }
    }
    p
}

/// Runs `selfplan plan` with `args`; the plan file as JSON.
fn plan(scenario: &Path, args: &[&str]) -> Value {
    let out = std::env::temp_dir().join(format!("selfplan-bench-{}.json", std::process::id()));
    let status = Command::new(selfplan())
        .arg("plan")
        .arg(scenario)
        .args(args)
        .arg("--out")
        .arg(&out)
        .arg("--quiet")
        .stdout(std::process::Stdio::null())
        .status();
    match status {
        Ok(s) if matches!(s.code(), Some(0 | 1)) => {}
        other => {
            eprintln!("bench: selfplan plan {args:?}: {other:?}");
            std::process::exit(3);
        }
    }
    let text = std::fs::read_to_string(&out).unwrap_or_default();
    let _ = std::fs::remove_file(&out);
    serde_json::from_str(&text).unwrap_or(Value::Null)
}

/// The walk with no goal to stop at, `gens` generations: a fixed amount of work.
fn fixed_walk(gens: u64) -> PathBuf {
    let sc = std::fs::read_to_string(root().join("scenarios/walk-24in.toml")).unwrap_or_default();
    let robot = root().join("robots/paper-robot.toml");
    let text = sc
        .replace(
            "max_generations = 2000",
            &format!("max_generations = {gens}"),
        )
        .replace("max_evaluations = 320000", "max_evaluations = 100000000")
        .replace("stop_on_goal = true", "stop_on_goal = false")
        .replace("../robots/paper-robot.toml", &robot.display().to_string());
    let path = std::env::temp_dir().join(format!(
        "selfplan-bench-{}-walk-{gens}.toml",
        std::process::id()
    ));
    if std::fs::write(&path, text).is_err() {
        eprintln!("bench: cannot write {}", path.display());
        std::process::exit(3);
    }
    path
}

/// Simulation work per second: modules simulated (plans differ in length, so plans per second
/// would not compare runs whose plans grew differently).
fn rate(v: &Value) -> f64 {
    v["modules_simulated"].as_f64().unwrap_or(0.0) / v["wall_seconds"].as_f64().unwrap_or(f64::NAN)
}

fn throughput(workers: &str) {
    let sc = fixed_walk(400);
    let (mut inproc, mut procs) = (Vec::new(), Vec::new());
    println!(
        "| round | in-process, {workers} threads: modules/s | processes, {workers} workers: modules/s |"
    );
    println!("|---:|---:|---:|");
    for round in 1..=3 {
        let a = plan(
            &sc,
            &["--islands", "4", "--in-process", "--threads", workers],
        );
        let b = plan(&sc, &["--islands", "4", "--workers", workers]);
        assert_eq!(a["plan"], b["plan"], "the same GA: the same plan");
        println!("| {round} | {:.0} | {:.0} |", rate(&a), rate(&b));
        inproc.push(rate(&a));
        procs.push(rate(&b));
    }
    let (a, b) = (median(&mut inproc), median(&mut procs));
    println!();
    println!(
        "4 islands x 400 generations of the walk (no goal stop), same plan both ways: processes / in-process = **{:.3}** (medians {:.0} and {:.0} simulated modules/s)",
        b / a,
        b,
        a
    );
    let _ = std::fs::remove_file(sc);
}

fn scaling(workers: &str) {
    // The same total work: islands x generations = 3200.
    println!("| islands | generations | modules simulated | wall s | modules/s | of the best |");
    println!("|---:|---:|---:|---:|---:|---:|");
    let mut rows = Vec::new();
    for n in [2u64, 4, 8, 16] {
        let sc = fixed_walk(3200 / n);
        let mut rates = Vec::new();
        let mut last = Value::Null;
        for _ in 0..2 {
            last = plan(&sc, &["--islands", &n.to_string(), "--workers", workers]);
            rates.push(rate(&last));
        }
        rows.push((n, last, median(&mut rates)));
        let _ = std::fs::remove_file(sc);
    }
    let best = rows.iter().map(|r| r.2).fold(0.0, f64::max);
    for (n, v, r) in &rows {
        println!(
            "| {n} | {} | {} | {:.1} | {r:.0} | {:.3} |",
            v["generations"],
            v["modules_simulated"],
            v["wall_seconds"].as_f64().unwrap_or(f64::NAN),
            r / best
        );
    }
    let worst = rows.iter().map(|r| r.2).fold(f64::INFINITY, f64::min);
    println!();
    println!(
        "slowest / fastest = **{:.3}** ({} sim-workers, medians of 2 runs each)",
        worst / best,
        workers
    );
}

fn step(workers: &str) {
    let seeds: u64 = std::env::var("BENCH_SEEDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(10);
    let sc = root().join("scenarios/step-5in.toml");
    println!("| seed | reached | evaluations | generations | wall s | plan executed |");
    println!("|---:|:---:|---:|---:|---:|---:|");
    let (mut ok, mut evals, mut walls) = (0, Vec::new(), Vec::new());
    for seed in 1..=seeds {
        let v = plan(
            &sc,
            &[
                "--seed",
                &seed.to_string(),
                "--islands",
                "4",
                "--workers",
                workers,
            ],
        );
        let reached = v["reached"] == true
            && v["verified"] == true
            && v["evaluations"].as_u64().is_some_and(|e| e <= 320_000);
        if reached {
            ok += 1;
            evals.push(v["evaluations"].as_f64().unwrap_or(f64::NAN));
            walls.push(v["wall_seconds"].as_f64().unwrap_or(f64::NAN));
        }
        println!(
            "| {seed} | {} | {} | {} | {:.1} | {} |",
            if reached { "yes" } else { "no" },
            v["evaluations"],
            v["generations"],
            v["wall_seconds"].as_f64().unwrap_or(f64::NAN),
            v["executed"]
        );
    }
    println!();
    println!(
        "step-5in on 4 island processes and {workers} sim-workers: **{ok}/{seeds}** seeds reached and verified within 320,000 evaluations; median {:.0} evaluations, {:.1} s",
        median(&mut evals),
        median(&mut walls)
    );
}

fn main() {
    let parts = std::env::var("BENCH_PARTS").unwrap_or_else(|_| "1,2,3".into());
    let workers = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .to_string();
    if parts.contains('1') {
        println!("### Throughput: processes against one process\n");
        throughput(&workers);
        println!();
    }
    if parts.contains('2') {
        println!("### 2 to 16 islands on {workers} cores\n");
        scaling(&workers);
        println!();
    }
    if parts.contains('3') {
        println!("### The 5 in step with 4 island processes\n");
        step(&workers);
    }
}
