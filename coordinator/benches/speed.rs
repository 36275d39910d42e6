//! Wall time to a verified plan as a user gets it: `target/release/selfplan plan SCENARIO --seed
//! S` run as a process (island and sim-worker processes included), seeds 1..=N, with incremental
//! evaluation (the default), with `--full-simulation`, and `--in-process`, in one run so the
//! ratios compare like with like. Also the scaling of part 4 of issue 13 (`BENCH_SCALING=1`):
//! stairs of 1, 2, 4 and 8 steps and walks of 12, 24, 48 and 96 in, with and without
//! incremental evaluation, on a budget of `BENCH_BUDGET` evaluations (default 20,000), and
//! its log-log plot (`docs/scaling.svg`).
//!
//! Run: `cargo build --release && cargo bench -p selfplan-coordinator --bench speed`.
//! `BENCH_SCENARIO` (default `scenarios/step-5in.toml`), `BENCH_SEEDS` (10), `BENCH_MODES`
//! (`incremental,full,in-process`). Prints Markdown for BENCHMARKS.md.

mod common;
use common::median;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn fail(msg: impl std::fmt::Display) -> ! {
    eprintln!("bench: {msg}");
    std::process::exit(2)
}

/// One `selfplan plan` run's figures.
#[derive(Debug, Clone)]
struct Run {
    wall: f64,
    reached: bool,
    evaluations: f64,
    modules: f64,
    applied: f64,
    first_generation: f64,
    decided_to_plan: f64,
}

fn plan(scenario: &Path, seed: u64, extra: &[&str], out: &Path) -> Run {
    let bin = root().join("target/release/selfplan");
    if !bin.is_file() {
        fail(format!(
            "{} is not built: cargo build --release",
            bin.display()
        ));
    }
    let t0 = Instant::now();
    let status = Command::new(&bin)
        .arg("plan")
        .arg(scenario)
        .args(["--seed", &seed.to_string(), "--quiet", "--out"])
        .arg(out)
        .args(extra)
        .stdout(std::process::Stdio::null())
        .status()
        .unwrap_or_else(|e| fail(format!("{}: {e}", bin.display())));
    let wall = t0.elapsed().as_secs_f64();
    if !matches!(status.code(), Some(0 | 1)) {
        fail(format!("selfplan plan {}: {status}", scenario.display()));
    }
    let text = std::fs::read_to_string(out).unwrap_or_else(|e| fail(e));
    let v: serde_json::Value = serde_json::from_str(&text).unwrap_or_else(|e| fail(e));
    let num = |x: &serde_json::Value| x.as_f64().unwrap_or(f64::NAN);
    Run {
        wall,
        reached: v["reached"] == true && v["verified"] == true,
        evaluations: num(&v["evaluations"]),
        modules: num(&v["modules_simulated"]),
        applied: num(&v["incremental"]["modules_applied"]),
        first_generation: num(&v["timing"]["first_generation_s"]),
        decided_to_plan: num(&v["timing"]["decided_to_plan_s"]),
    }
}

fn worst(v: &[f64]) -> f64 {
    v.iter().copied().fold(f64::NAN, f64::max)
}

fn env_or<T: std::str::FromStr>(key: &str, default: T) -> T {
    std::env::var(key)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

fn modes(m: &str) -> &'static [&'static str] {
    match m {
        "incremental" => &[],
        "full" => &["--full-simulation"],
        "in-process" => &["--in-process"],
        "in-process-full" => &["--in-process", "--full-simulation"],
        other => fail(format!("BENCH_MODES: unknown mode {other}")),
    }
}

fn main() {
    let tmp = std::env::temp_dir().join(format!("selfplan-speed-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap_or_else(|e| fail(e));
    if std::env::var("BENCH_SCALING").is_ok() {
        scaling(&tmp);
        return;
    }
    let scenario = root()
        .join(std::env::var("BENCH_SCENARIO").unwrap_or_else(|_| "scenarios/step-5in.toml".into()));
    let seeds: u64 = env_or("BENCH_SEEDS", 10);
    let mode_list =
        std::env::var("BENCH_MODES").unwrap_or_else(|_| "incremental,full,in-process".into());
    let names: Vec<&str> = mode_list.split(',').collect();
    let mut all: Vec<Vec<Run>> = vec![Vec::new(); names.len()];
    println!(
        "| seed | mode | reached | evaluations | wall s | modules simulated | modules applied | first generation s | decided to plan s |"
    );
    println!("|---:|---|:---:|---:|---:|---:|---:|---:|---:|");
    for seed in 1..=seeds {
        // Modes alternate within a seed, so a slow spell of the machine hits them alike.
        for (k, m) in names.iter().enumerate() {
            let r = plan(
                &scenario,
                seed,
                modes(m),
                &tmp.join(format!("{m}-{seed}.json")),
            );
            println!(
                "| {seed} | {m} | {} | {:.0} | {:.2} | {:.0} | {:.0} | {:.3} | {:.3} |",
                if r.reached { "yes" } else { "no" },
                r.evaluations,
                r.wall,
                r.modules,
                r.applied,
                r.first_generation,
                r.decided_to_plan
            );
            all[k].push(r);
        }
    }
    println!();
    println!(
        "| mode | reached | median wall s | worst wall s | median evaluations | modules simulated per evaluation | modules applied per evaluation | median first generation s | median decided to plan s |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|");
    let mut medians = Vec::new();
    for (m, runs) in names.iter().zip(&all) {
        let walls: Vec<f64> = runs.iter().map(|r| r.wall).collect();
        let evals: f64 = runs.iter().map(|r| r.evaluations).sum();
        let med = median(&mut walls.clone());
        medians.push(med);
        println!(
            "| {m} | {}/{} | {:.2} | {:.2} | {:.0} | {:.1} | {:.1} | {:.3} | {:.3} |",
            runs.iter().filter(|r| r.reached).count(),
            runs.len(),
            med,
            worst(&walls),
            median(&mut runs.iter().map(|r| r.evaluations).collect()),
            runs.iter().map(|r| r.modules).sum::<f64>() / evals,
            runs.iter().map(|r| r.applied).sum::<f64>() / evals,
            median(&mut runs.iter().map(|r| r.first_generation).collect()),
            median(&mut runs.iter().map(|r| r.decided_to_plan).collect()),
        );
    }
    for (m, med) in names.iter().zip(&medians).skip(1) {
        println!();
        println!("median wall, {m} / {}: {:.2}x", names[0], med / medians[0]);
    }
}

/// Writes a variant of a shipped scenario with `edit` applied, robot path made absolute.
fn variant(dir: &Path, base: &str, name: &str, edit: &dyn Fn(String) -> String) -> PathBuf {
    let text = std::fs::read_to_string(root().join(base)).unwrap_or_else(|e| fail(e));
    let robot = root().join("robots/paper-robot.toml");
    let text = text.replace(
        "\"../robots/paper-robot.toml\"",
        &format!("{:?}", robot.display().to_string()),
    );
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, edit(text)).unwrap_or_else(|e| fail(e));
    path
}

/// Stairs of `n` steps of 4 in rise and 12 in tread, from the 4-step scenario.
fn stairs(n: usize) -> impl Fn(String) -> String {
    move |text: String| {
        let start = text
            .find("[[terrain.step]]")
            .unwrap_or_else(|| fail("no steps"));
        let end = text
            .find("[increments]")
            .unwrap_or_else(|| fail("no increments"));
        let mut steps = String::new();
        let mut at = 0.4;
        for k in 0..n {
            steps.push_str(&format!("[[terrain.step]]\nat = {at:.4}\nrise = 0.1016\n"));
            if k + 1 < n {
                steps.push_str("run = 0.3048\n");
                at += 0.3048;
            }
            steps.push('\n');
        }
        let goal = at + 0.1456;
        let text = format!("{}{}{}", &text[..start], steps, &text[end..]);
        text.replacen("goal_x = 1.46", &format!("goal_x = {goal:.4}"), 1)
    }
}

fn scaling(tmp: &Path) {
    let budget: u64 = env_or("BENCH_BUDGET", 200_000);
    let full_budget: u64 = env_or("BENCH_FULL_BUDGET", 20_000);
    let seed: u64 = env_or("BENCH_SEED", 1);
    scaling_runs(tmp, seed, &[("incremental", budget), ("full", full_budget)]);
}

fn scaling_runs(tmp: &Path, seed: u64, modes: &[(&'static str, u64)]) {
    let with_budget = |budget: u64| {
        move |t: String| {
            t.replace("max_generations = 8000", "max_generations = 2000")
                .replace(
                    "max_evaluations = 1280000",
                    &format!("max_evaluations = {budget}"),
                )
                .replace(
                    "max_evaluations = 320000",
                    &format!("max_evaluations = {budget}"),
                )
        }
    };
    // (task, mode, budget, scenario file)
    let mut tasks: Vec<(String, &'static str, u64, PathBuf)> = Vec::new();
    for &(mode, budget) in modes {
        let edit = with_budget(budget);
        for n in [1usize, 2, 4, 8] {
            let s = stairs(n);
            let name = format!("stairs-{n}x4in");
            let file = format!("{name}-{mode}");
            let p = variant(tmp, "scenarios/stairs-4x4in.toml", &file, &|t| edit(s(t)));
            tasks.push((name, mode, budget, p));
        }
        for inches in [12u32, 24, 48, 96] {
            let name = format!("walk-{inches}in");
            let goal = f64::from(inches) * selfplan_sim::INCH;
            let file = format!("{name}-{mode}");
            let p = variant(tmp, "scenarios/walk-24in.toml", &file, &|t| {
                edit(t.replace(
                    "goal_x = 0.6096            # 24 in",
                    &format!("goal_x = {goal:.4}"),
                ))
            });
            tasks.push((name, mode, budget, p));
        }
    }
    println!(
        "| task | mode | budget | reached | evaluations | wall s | executed modules of the best | modules simulated per evaluation | modules applied per evaluation | wall ms per 1000 evaluations |"
    );
    println!("|---|---|---:|:---:|---:|---:|---:|---:|---:|---:|");
    let mut points: Vec<(String, &'static str, f64, f64)> = Vec::new();
    for (name, m, budget, path) in &tasks {
        let extra: &[&str] = if *m == "full" {
            &["--full-simulation"]
        } else {
            &[]
        };
        let out = tmp.join(format!("{name}-{m}.json"));
        let r = plan(path, seed, extra, &out);
        let executed = std::fs::read_to_string(&out)
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .and_then(|v| v["executed"].as_f64())
            .unwrap_or(f64::NAN);
        let per = r.applied / r.evaluations;
        println!(
            "| {name} | {m} | {budget} | {} | {:.0} | {:.2} | {executed:.0} | {:.1} | {per:.1} | {:.1} |",
            if r.reached { "yes" } else { "no" },
            r.evaluations,
            r.wall,
            r.modules / r.evaluations,
            1000.0 * 1000.0 * r.wall / r.evaluations
        );
        points.push((name.clone(), m, r.modules / r.evaluations, per));
    }
    let svg = root().join("docs/scaling.svg");
    if let Err(e) = plot(&svg, &points) {
        fail(format!("{}: {e}", svg.display()));
    }
    println!();
    println!("plot: {}", svg.display());
}

/// Modules applied per evaluation against modules simulated per evaluation (the plans'
/// executed length, as if simulated from the start), log-log, one point per task and mode.
fn plot(
    path: &Path,
    points: &[(String, &str, f64, f64)],
) -> Result<(), Box<dyn std::error::Error>> {
    selfplan_coordinator::pictures::register_font();
    let root = SVGBackend::new(path, (800, 560)).into_drawing_area();
    root.fill(&WHITE)?;
    let xs: Vec<f64> = points.iter().map(|p| p.2).collect();
    let ys: Vec<f64> = points.iter().map(|p| p.3).collect();
    let lo = xs
        .iter()
        .chain(&ys)
        .copied()
        .fold(f64::INFINITY, f64::min)
        .max(0.1)
        / 1.5;
    let hi = xs.iter().chain(&ys).copied().fold(0.0, f64::max) * 1.5;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Cost of one evaluation as the task grows",
            ("sans-serif", 22),
        )
        .margin(16)
        .x_label_area_size(44)
        .y_label_area_size(60)
        .build_cartesian_2d((lo..hi).log_scale(), (lo..hi).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("modules per evaluation if simulated from the start (plan length)")
        .y_desc("modules applied per evaluation")
        .draw()?;
    chart
        .draw_series(LineSeries::new([(lo, lo), (hi, hi)], BLACK.mix(0.3)))?
        .label("applied = from the start")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 16, y)], BLACK.mix(0.3)));
    for (mode, colour) in [("full", RED), ("incremental", BLUE)] {
        let pts: Vec<(f64, f64)> = points
            .iter()
            .filter(|p| p.1 == mode)
            .map(|p| (p.2, p.3))
            .collect();
        chart
            .draw_series(
                pts.iter()
                    .map(|&(x, y)| Circle::new((x, y), 5, colour.filled())),
            )?
            .label(mode)
            .legend(move |(x, y)| Circle::new((x + 8, y), 5, colour.filled()));
        for p in points.iter().filter(|p| p.1 == mode) {
            chart.draw_series(std::iter::once(Text::new(
                p.0.clone(),
                (p.2, p.3 * 1.12),
                ("sans-serif", 11),
            )))?;
        }
    }
    chart
        .configure_series_labels()
        .border_style(BLACK)
        .background_style(WHITE.mix(0.9))
        .position(SeriesLabelPosition::UpperLeft)
        .draw()?;
    root.present()?;
    Ok(())
}
