//! `selfplan compare`: the planners a user could pick instead of the island GA, on the same
//! scenario, simulator, reduced inventory and evaluation budget, seed by seed; writes
//! `compare.csv` (a row per run, as each ends), `summary.csv` (success rates with Wilson
//! intervals, medians with bootstrap intervals, paired Wilcoxon tests against the default) and
//! `compare.svg`/`.png`.

use crate::formats::files::{self, OutputError};
use crate::formats::scenario::{Scenario, ScenarioError};
use crate::limits::{MAX_BEAM_WIDTH, MAX_CLIMBERS, MAX_THREADS};
use crate::pictures::{self, PictureError};
use crate::run::error::SearchError;
use crate::run::flags::SearchFlags;
use crate::run::prepared::{Prepared, prepare};
use crate::search::evaluate::ThreadedEvaluator;
use crate::search::search as run_search;
use crate::study::planners::{BeamParams, PlannerRun, RmhcParams, beam, random_search, rmhc};
use crate::study::stats::{Z95, bootstrap_median, median, quantile, wilcoxon_signed_rank, wilson};
use selfplan_proto::Exit;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// The planners, in the order they are reported.
pub const METHODS: [&str; 5] = ["random", "rmhc", "beam", "paper-ga", "islands"];
/// The planner the others are tested against.
const DEFAULT: &str = "islands";

/// Why a comparison cannot run or be summarised.
#[derive(Debug, thiserror::Error)]
pub enum CompareError {
    /// A flag out of its range (exit 2).
    #[error("{flag}: {why}")]
    Flag { flag: &'static str, why: String },
    /// A line of a compare.csv read back that does not parse (exit 2).
    #[error("{} line {line}: {why}", path.display())]
    Row {
        path: PathBuf,
        line: usize,
        why: &'static str,
    },
    #[error("{}", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: crate::formats::files::InputError,
    },
    #[error("--out")]
    Output(#[source] OutputError),
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    #[error(transparent)]
    Search(#[from] SearchError),
    #[error(transparent)]
    Picture(#[from] PictureError),
}

impl CompareError {
    /// The exit code this error means.
    pub fn exit(&self) -> Exit {
        match self {
            CompareError::Search(e) => e.exit(),
            CompareError::Picture(_) => Exit::Internal,
            _ => Exit::BadInput,
        }
    }
}

fn flag(flag: &'static str, why: impl Into<String>) -> CompareError {
    CompareError::Flag {
        flag,
        why: why.into(),
    }
}

fn write(path: &std::path::Path, text: &str) -> Result<(), CompareError> {
    files::write_file(path, text.as_bytes()).map_err(CompareError::Output)
}

/// `selfplan compare`'s arguments.
#[derive(clap::Args, Debug)]
pub struct CompareArgs {
    scenario: PathBuf,
    /// Planners, comma-separated, of: random, rmhc, beam, paper-ga, islands.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "random,rmhc,beam,paper-ga,islands"
    )]
    methods: Vec<String>,
    /// Seeds 1..=K for every planner (runs are paired by seed).
    #[arg(long, default_value_t = 20)]
    seeds: u64,
    /// Directory for compare.csv, summary.csv and compare.svg/.png.
    #[arg(long, default_value = "compare")]
    out: PathBuf,
    /// Evaluations each run may spend; default: the scenario's `[stop] max_evaluations`.
    #[arg(long)]
    budget: Option<u64>,
    /// Threads each run evaluates on; default: the machine's cores.
    #[arg(long)]
    threads: Option<usize>,
    /// Beam search: states kept at each level.
    #[arg(long, default_value_t = 16)]
    beam_width: usize,
    /// Hill climbing: independent climbers.
    #[arg(long, default_value_t = 8)]
    climbers: usize,
    /// Hill climbing: steps without a gain after which a climber restarts.
    #[arg(long, default_value_t = 400)]
    restart_after: u64,
    /// Run nothing: read DIR/compare.csv (this scenario's rows) and write the summary and the
    /// plot again from it.
    #[arg(long)]
    summarise_only: bool,
}

/// The rows of `scenario` in a compare.csv (as [`csv_rows`] writes it).
fn read_rows(path: &std::path::Path, scenario: &str) -> Result<Vec<Row>, CompareError> {
    let text = crate::formats::files::read_input_text(path, crate::formats::files::FileKind::Runs)
        .map_err(|source| CompareError::Read {
            path: path.to_path_buf(),
            source,
        })?;
    let bad = |line: usize, why: &'static str| CompareError::Row {
        path: path.to_path_buf(),
        line,
        why,
    };
    let mut rows = Vec::new();
    for (n, line) in text.lines().enumerate().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != 11 {
            return Err(bad(n + 1, "not 11 fields"));
        }
        if f[0] != scenario {
            continue;
        }
        let num = |i: usize| -> Result<u64, CompareError> {
            f[i].parse().map_err(|_| bad(n + 1, "not a number"))
        };
        let real = |i: usize| -> Result<f64, CompareError> {
            f[i].parse().map_err(|_| bad(n + 1, "not a number"))
        };
        let to_success = if f[4].is_empty() {
            None
        } else {
            Some((num(4)?, num(5)?))
        };
        rows.push(Row {
            method: f[1].to_string(),
            seed: num(2)?,
            reached: f[3] == "true",
            to_success,
            evaluations: num(6)?,
            modules: num(7)?,
            wall_s: real(8)?,
            fitness: real(9)?,
            executed: u32::try_from(num(10)?).map_err(|_| bad(n + 1, "executed too large"))?,
        });
    }
    Ok(rows)
}

/// Writes summary.csv and the plot of `rows`.
fn summarise(
    name: &str,
    methods: &[String],
    rows: &[Row],
    a: &CompareArgs,
    budget: u64,
    csv: &std::path::Path,
) -> Result<(), CompareError> {
    let (text, plot) = summary(name, methods, rows);
    write(&a.out.join("summary.csv"), &text)?;
    let seeds = rows.iter().map(|r| r.seed).max().unwrap_or(0);
    let title = format!("{name}: {seeds} seed(s), budget {budget} evaluations");
    let files = pictures::comparison(&a.out.join("compare"), &title, &plot)?;
    print!("{text}");
    crate::outln!(
        "wrote {}, {} and {}",
        csv.display(),
        a.out.join("summary.csv").display(),
        files
            .iter()
            .map(|f| f.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(())
}

/// One run of one planner.
#[derive(Clone, Debug)]
struct Row {
    method: String,
    seed: u64,
    reached: bool,
    to_success: Option<(u64, u64)>,
    evaluations: u64,
    modules: u64,
    wall_s: f64,
    fitness: f64,
    executed: u32,
}

fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// The paper's GA on the scenario, as `scenarios/step-5in-paper-ga.toml` sets it: one
/// population, tournaments of 3, cuts and mutation sites uniform over the whole plan, no
/// insertion, deletion or restarts.
fn paper_ga(p: &Prepared) -> Result<Prepared, SearchError> {
    let mut sc = p.sc.clone();
    sc.islands.count = 1;
    sc.ga.tournament = 3;
    sc.ga.insert_rate = 0.0;
    sc.ga.delete_rate = 0.0;
    sc.ga.focus = false;
    sc.ga.tail_mean = 0.0;
    sc.ga.restart_after = 0;
    prepare(sc)
}

/// Leaves the scenario only the evaluation budget (and the goal) to stop it.
fn budget_only(sc: &mut Scenario, budget: u64) {
    sc.stop.max_evaluations = Some(budget);
    sc.stop.max_generations = None;
    sc.stop.stall_generations = None;
    sc.stop.max_wall_seconds = None;
    sc.stop.stop_on_goal = true;
}

fn row_of(method: &str, seed: u64, run: PlannerRun, wall_s: f64) -> Row {
    let best = run.best.as_ref();
    Row {
        method: method.into(),
        seed,
        reached: run.first_success.is_some(),
        to_success: run.first_success,
        evaluations: run.evaluations,
        modules: run.modules,
        wall_s,
        fitness: best.map_or(f64::NEG_INFINITY, |b| b.eval.fitness),
        executed: best.map_or(0, |b| b.eval.executed),
    }
}

fn run_one(
    a: &CompareArgs,
    method: &str,
    seed: u64,
    p: &Prepared,
    paper: &Prepared,
    budget: u64,
    interrupted: &Arc<AtomicBool>,
) -> Result<Row, CompareError> {
    let threads = a.threads.unwrap_or_else(cores).max(1);
    let started = Instant::now();
    let flags = SearchFlags {
        in_process: true,
        threads: Some(threads),
        quiet: true,
        ..SearchFlags::default()
    };
    let ga = &p.sc.ga;
    let spec = flags.incremental();
    let fresh = || ThreadedEvaluator::new(&p.sim, threads, spec);
    let run = match method {
        "random" => random_search(&p.genes, ga, budget, seed, &mut fresh(), interrupted),
        "rmhc" => {
            let params = RmhcParams {
                climbers: a.climbers.max(1),
                restart_after: a.restart_after,
            };
            rmhc(
                &p.genes,
                ga,
                &params,
                budget,
                seed,
                &mut fresh(),
                interrupted,
            )
        }
        "beam" => {
            let params = BeamParams {
                width: a.beam_width.max(1),
                threads,
            };
            beam(&p.sim, &p.genes, ga, &params, budget, seed, interrupted)
        }
        "paper-ga" | "islands" => {
            let on = if method == "paper-ga" { paper } else { p };
            let o = run_search(
                &flags,
                on,
                seed,
                interrupted,
                &mut crate::run::view::QuietView,
            )?;
            PlannerRun {
                evaluations: o.evaluations,
                modules: o.incremental.modules_applied,
                first_success: o
                    .first_success
                    .map(|(_, e)| (e, o.incremental.modules_applied)),
                best: o.best,
            }
        }
        other => {
            return Err(flag(
                "--methods",
                format!(
                    "unknown planner {other:?}; the planners are {}",
                    METHODS.join(", ")
                ),
            ));
        }
    };
    Ok(row_of(method, seed, run, started.elapsed().as_secs_f64()))
}

fn csv_rows(scenario: &str, rows: &[Row]) -> String {
    let mut s = String::from(
        "scenario,method,seed,reached,evaluations_to_success,modules_to_success,evaluations,modules,wall_s,final_fitness,executed\n",
    );
    for r in rows {
        let (e, m) = r
            .to_success
            .map_or((String::new(), String::new()), |(e, m)| {
                (e.to_string(), m.to_string())
            });
        let _ = writeln!(
            s,
            "{scenario},{},{},{},{e},{m},{},{},{:.3},{:.6},{}",
            r.method, r.seed, r.reached, r.evaluations, r.modules, r.wall_s, r.fitness, r.executed
        );
    }
    s
}

fn fmt(v: Option<f64>) -> String {
    v.map_or(String::new(), |x| format!("{x:.6}"))
}

/// The summary, one line per method; also returns what the plot needs.
fn summary(
    scenario: &str,
    methods: &[String],
    rows: &[Row],
) -> (String, Vec<pictures::MethodResult>) {
    let mut s = String::from(
        "scenario,method,runs,successes,success_rate,wilson_low,wilson_high,median_evaluations_to_success,bootstrap_low,bootstrap_high,median_modules_to_success,median_wall_s,median_final_fitness,fitness_q1,fitness_q3,paired_seeds,p_evaluations_vs_islands,p_fitness_vs_islands\n",
    );
    let mut plot = Vec::new();
    let of = |m: &str| -> Vec<&Row> { rows.iter().filter(|r| r.method == m).collect() };
    let base = of(DEFAULT);
    for m in methods {
        let rs = of(m);
        let n = rs.len() as u64;
        let k = rs.iter().filter(|r| r.reached).count() as u64;
        let (lo, hi) = wilson(k, n, Z95);
        let evals: Vec<f64> = rs
            .iter()
            .filter_map(|r| r.to_success.map(|(e, _)| e as f64))
            .collect();
        let modules: Vec<f64> = rs
            .iter()
            .filter_map(|r| r.to_success.map(|(_, m)| m as f64))
            .collect();
        let walls: Vec<f64> = rs.iter().map(|r| r.wall_s).collect();
        let fit: Vec<f64> = rs.iter().map(|r| r.fitness).collect();
        let boot = bootstrap_median(&evals, 2000, 1);
        // Paired by seed against the default; a failure counts as worse than any success.
        let pairs: Vec<(&Row, &Row)> = rs
            .iter()
            .filter_map(|r| base.iter().find(|b| b.seed == r.seed).map(|b| (*r, *b)))
            .collect();
        let (pe, pf) = if m == DEFAULT || pairs.is_empty() {
            (None, None)
        } else {
            let cost = |r: &Row| r.to_success.map_or(f64::INFINITY, |(e, _)| e as f64);
            let x: Vec<f64> = pairs.iter().map(|(r, _)| cost(r)).collect();
            let y: Vec<f64> = pairs.iter().map(|(_, b)| cost(b)).collect();
            let fx: Vec<f64> = pairs.iter().map(|(r, _)| r.fitness).collect();
            let fy: Vec<f64> = pairs.iter().map(|(_, b)| b.fitness).collect();
            (
                Some(wilcoxon_signed_rank(&x, &y).p),
                Some(wilcoxon_signed_rank(&fx, &fy).p),
            )
        };
        let _ = writeln!(
            s,
            "{scenario},{m},{n},{k},{:.4},{lo:.4},{hi:.4},{},{},{},{},{},{},{},{},{},{},{}",
            if n > 0 { k as f64 / n as f64 } else { 0.0 },
            fmt(median(&evals)),
            fmt(boot.map(|b| b.0)),
            fmt(boot.map(|b| b.1)),
            fmt(median(&modules)),
            fmt(median(&walls)),
            fmt(median(&fit)),
            fmt(quantile(&fit, 0.25)),
            fmt(quantile(&fit, 0.75)),
            pairs.len(),
            fmt(pe),
            fmt(pf),
        );
        plot.push(pictures::MethodResult {
            name: m.clone(),
            rate: if n > 0 { k as f64 / n as f64 } else { 0.0 },
            low: lo,
            high: hi,
            to_success: evals,
            runs: rs.len(),
        });
    }
    (s, plot)
}

/// Runs the comparison `a` asks for (until `interrupted`), printing a line per run; exit 0, or 1
/// when interrupted (the summary covers the runs that ended).
pub fn compare(a: &CompareArgs, interrupted: &Arc<AtomicBool>) -> Result<Exit, CompareError> {
    if a.seeds == 0 {
        return Err(flag("--seeds 0", "at least one seed is needed"));
    }
    let mut methods = Vec::new();
    for m in &a.methods {
        let m = m.trim();
        if !METHODS.contains(&m) {
            return Err(flag(
                "--methods",
                format!(
                    "unknown planner {m:?}; the planners are {}",
                    METHODS.join(", ")
                ),
            ));
        }
        if !methods.iter().any(|x: &String| x == m) {
            methods.push(m.to_string());
        }
    }
    if methods.is_empty() {
        return Err(flag("--methods", "no planner given"));
    }
    if a.budget == Some(0) {
        return Err(flag("--budget 0", "at least one evaluation is needed"));
    }
    if a.threads == Some(0) || a.threads.is_some_and(|t| t > MAX_THREADS) {
        return Err(flag(
            "--threads",
            format!("must be within 1..={MAX_THREADS}"),
        ));
    }
    if a.beam_width == 0
        || a.beam_width > MAX_BEAM_WIDTH
        || a.climbers == 0
        || a.climbers > MAX_CLIMBERS
    {
        return Err(flag(
            "--beam-width and --climbers",
            format!("must be within 1..={MAX_BEAM_WIDTH} and 1..={MAX_CLIMBERS}"),
        ));
    }
    let mut sc = Scenario::load(&a.scenario)?;
    let budget = a.budget.or(sc.stop.max_evaluations).unwrap_or(320_000);
    files::make_out_dir(&a.out).map_err(CompareError::Output)?;
    budget_only(&mut sc, budget);
    let p = prepare(sc)?;
    let paper = paper_ga(&p)?;
    let name = p.sc.name.clone();
    let csv = a.out.join("compare.csv");
    if a.summarise_only {
        let rows = read_rows(&csv, &name)?;
        summarise(&name, &methods, &rows, a, budget, &csv)?;
        return Ok(Exit::Success);
    }
    let mut rows = Vec::new();
    crate::outln!(
        "compare {name}: {} planner(s) x {} seed(s), budget {budget} evaluations each",
        methods.len(),
        a.seeds
    );
    'runs: for seed in 1..=a.seeds {
        for m in &methods {
            if interrupted.load(Ordering::SeqCst) {
                break 'runs;
            }
            let r = run_one(a, m, seed, &p, &paper, budget, interrupted)?;
            if interrupted.load(Ordering::SeqCst) {
                // A run cut short is not a run of the budget: it is left out.
                break 'runs;
            }
            crate::outln!(
                "{m:>8} seed {seed:>3}: {} after {} evaluations ({} modules), {:.2} s, best fitness {:.3}",
                if r.reached { "goal" } else { "no goal" },
                r.to_success.map_or(r.evaluations, |(e, _)| e),
                r.to_success.map_or(r.modules, |(_, m)| m),
                r.wall_s,
                r.fitness
            );
            rows.push(r);
            // Each run is on disk as soon as it ends.
            write(&csv, &csv_rows(&name, &rows))?;
        }
    }
    summarise(&name, &methods, &rows, a, budget, &csv)?;
    if interrupted.load(Ordering::SeqCst) {
        crate::errln!("selfplan: compare interrupted: the summary covers the runs that ended");
        return Ok(Exit::NotReached);
    }
    Ok(Exit::Success)
}
