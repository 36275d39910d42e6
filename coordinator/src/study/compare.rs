//! `selfplan compare`: the planners a user could pick instead of the island GA, on the same
//! scenario, simulator, reduced inventory and evaluation budget, seed by seed; writes
//! `compare.csv` (a row per run, as each ends), `summary.csv` (success rates with Wilson
//! intervals, medians with bootstrap intervals, paired Wilcoxon tests against the default,
//! ranked by modules applied to success) and `compare.svg`/`.png`. With `--tune`, every planner
//! first tries the same number of settings from its grid ([`Method::grid`]) on tuning seeds
//! disjoint from the test seeds (`tune.csv`) and runs the test seeds with the settings it did
//! best with.

use crate::formats::files::{self, OutputError};
use crate::formats::scenario::{Scenario, ScenarioError};
use crate::limits::{MAX_BEAM_WIDTH, MAX_CLIMBERS, MAX_THREADS};
use crate::pictures::{self, PictureError};
use crate::run::error::SearchError;
use crate::run::flags::SearchFlags;
use crate::run::prepared::{Prepared, prepare};
use crate::search::evaluate::ThreadedEvaluator;
use crate::search::search as run_search;
use crate::study::planners::{
    BeamParams, BestFirstParams, PlannerRun, RmhcParams, beam, best_first, random_search, rmhc,
};
use crate::study::stats::{Z95, bootstrap_median, median, quantile, wilcoxon_signed_rank, wilson};
use selfplan_proto::Exit;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// The planners, in the order they are reported.
pub const METHODS: [&str; 7] = [
    "random",
    "rmhc",
    "beam",
    "paper-ga",
    "islands",
    "gait",
    "best-first",
];

/// Settings tried per planner by `--tune` (every planner the same number).
pub const TUNE_SETTINGS: usize = 4;
/// The first tuning seed: tuning seeds are `TUNE_SEED_BASE + 1 ..`, never a test seed.
pub const TUNE_SEED_BASE: u64 = 1_000_000;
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
    /// Planners, comma-separated, of: random, rmhc, beam, paper-ga, islands, gait, best-first.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "random,rmhc,beam,paper-ga,islands,gait,best-first"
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
    /// Gait search: climbers (crawl gaits changed a phrase at a time).
    #[arg(long, default_value_t = 8)]
    gait_climbers: usize,
    /// Best-first search: fitness per metre of stability margin in a partial plan's priority.
    #[arg(long, default_value_t = 300.0)]
    stability_weight: f64,
    /// Tune every planner first: each tries the same number of settings of its grid on
    /// --tune-seeds tuning seeds (never test seeds), then the test seeds run with its best
    /// (most successes, then fewest modules applied to success, then fitness).
    #[arg(long)]
    tune: bool,
    /// Tuning seeds per setting with --tune.
    #[arg(long, default_value_t = 2)]
    tune_seeds: u64,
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
        if f.len() != 12 {
            return Err(bad(n + 1, "not 12 fields"));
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
            settings: f[11].to_string(),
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
    /// The settings it ran with (`key=value;...`).
    settings: String,
}

fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Leaves the scenario only the evaluation budget (and the goal) to stop it.
fn budget_only(sc: &mut Scenario, budget: u64) {
    sc.stop.max_evaluations = Some(budget);
    sc.stop.max_generations = None;
    sc.stop.stall_generations = None;
    sc.stop.max_wall_seconds = None;
    sc.stop.stop_on_goal = true;
}

fn row_of(m: &Method, seed: u64, run: PlannerRun, wall_s: f64) -> Row {
    let best = run.best.as_ref();
    Row {
        method: m.name().into(),
        seed,
        reached: run.first_success.is_some(),
        to_success: run.first_success,
        evaluations: run.evaluations,
        modules: run.modules,
        wall_s,
        fitness: best.map_or(f64::NEG_INFINITY, |b| b.eval.fitness),
        executed: best.map_or(0, |b| b.eval.executed),
        settings: m.settings(),
    }
}

/// A planner with its settings: what one run of `compare` runs.
#[derive(Clone, Debug, PartialEq)]
pub enum Method {
    Random,
    Rmhc(RmhcParams),
    Beam {
        width: usize,
    },
    /// The paper's GA with this population.
    PaperGa {
        population: usize,
    },
    /// The islands (the default planner, `selfplan plan`) with these GA settings.
    Islands {
        population: usize,
        tail_mean: f64,
    },
    /// The gait search alone: one island of `climbers` gait climbers.
    Gait {
        climbers: usize,
        restart_after: u64,
    },
    BestFirst {
        stability_weight: f64,
    },
}

impl Method {
    /// The planner's name.
    pub fn name(&self) -> &'static str {
        match self {
            Method::Random => "random",
            Method::Rmhc(_) => "rmhc",
            Method::Beam { .. } => "beam",
            Method::PaperGa { .. } => "paper-ga",
            Method::Islands { .. } => "islands",
            Method::Gait { .. } => "gait",
            Method::BestFirst { .. } => "best-first",
        }
    }

    /// Its settings, `key=value;...` (the `settings` columns).
    pub fn settings(&self) -> String {
        match self {
            Method::Random => format!("batch={}", crate::study::planners::RANDOM_BATCH),
            Method::Rmhc(p) => format!("climbers={};restart_after={}", p.climbers, p.restart_after),
            Method::Beam { width } => format!("width={width}"),
            Method::PaperGa { population } => format!("population={population}"),
            Method::Islands {
                population,
                tail_mean,
            } => format!("population={population};tail_mean={tail_mean}"),
            Method::Gait {
                climbers,
                restart_after,
            } => format!("climbers={climbers};climb_restart_after={restart_after}"),
            Method::BestFirst { stability_weight } => {
                format!("stability_weight={stability_weight}")
            }
        }
    }

    /// The planner `name` with the settings of the command line (and the scenario's GA).
    fn of_flags(name: &str, a: &CompareArgs, sc: &Scenario) -> Option<Method> {
        Some(match name {
            "random" => Method::Random,
            "rmhc" => Method::Rmhc(RmhcParams {
                climbers: a.climbers,
                restart_after: a.restart_after,
            }),
            "beam" => Method::Beam {
                width: a.beam_width,
            },
            "paper-ga" => Method::PaperGa {
                population: sc.ga.population,
            },
            "islands" => Method::Islands {
                population: sc.ga.population,
                tail_mean: sc.ga.tail_mean,
            },
            "gait" => Method::Gait {
                climbers: a.gait_climbers,
                restart_after: sc.ga.climb_restart_after,
            },
            "best-first" => Method::BestFirst {
                stability_weight: a.stability_weight,
            },
            _ => return None,
        })
    }

    /// The [`TUNE_SETTINGS`] settings `--tune` tries for planner `name`, the command line's
    /// first (so a tie keeps them). `random` has nothing to tune: its one setting is tried once.
    pub fn grid(name: &str, a: &CompareArgs, sc: &Scenario) -> Vec<Method> {
        let Some(first) = Method::of_flags(name, a, sc) else {
            return Vec::new();
        };
        let others: Vec<Method> = match name {
            "rmhc" => [(2, 400), (2, 5000), (8, 5000), (32, 400)]
                .map(|(climbers, restart_after)| {
                    Method::Rmhc(RmhcParams {
                        climbers,
                        restart_after,
                    })
                })
                .to_vec(),
            "beam" => [4, 16, 64, 256]
                .map(|width| Method::Beam { width })
                .to_vec(),
            "paper-ga" => [20, 40, 100, 200]
                .map(|population| Method::PaperGa { population })
                .to_vec(),
            "islands" => [(20, 3.0), (40, 3.0), (40, 0.0), (80, 3.0)]
                .map(|(population, tail_mean)| Method::Islands {
                    population,
                    tail_mean,
                })
                .to_vec(),
            "gait" => [(4, 100), (8, 500), (16, 500), (32, 2000)]
                .map(|(climbers, restart_after)| Method::Gait {
                    climbers,
                    restart_after,
                })
                .to_vec(),
            "best-first" => [0.0, 100.0, 300.0, 1000.0]
                .map(|stability_weight| Method::BestFirst { stability_weight })
                .to_vec(),
            _ => Vec::new(),
        };
        let mut grid = vec![first];
        for m in others {
            if grid.len() >= TUNE_SETTINGS {
                break;
            }
            if !grid.contains(&m) {
                grid.push(m);
            }
        }
        grid
    }
}

/// The scenario a GA-run planner runs: the paper's GA (as `scenarios/step-5in-paper-ga.toml`
/// sets it: one population, tournaments of 3, cuts and mutation sites uniform over the whole
/// plan, no insertion, deletion or restarts), the islands with their settings, or one island
/// of gait climbers.
fn prepared_for(m: &Method, p: &Prepared) -> Result<Option<Prepared>, SearchError> {
    let mut sc = p.sc.clone();
    match m {
        Method::PaperGa { population } => {
            sc.islands.count = 1;
            sc.islands.strategies = vec![selfplan_island::Strategy::Ga];
            sc.ga.population = *population;
            sc.ga.tournament = 3.min(*population);
            sc.ga.elitism = sc.ga.elitism.min(population - 1);
            sc.ga.insert_rate = 0.0;
            sc.ga.delete_rate = 0.0;
            sc.ga.focus = false;
            sc.ga.tail_mean = 0.0;
            sc.ga.restart_after = 0;
        }
        Method::Islands {
            population,
            tail_mean,
        } => {
            if *population == p.sc.ga.population && *tail_mean == p.sc.ga.tail_mean {
                return Ok(None);
            }
            sc.ga.population = *population;
            sc.ga.tournament = sc.ga.tournament.min(*population);
            sc.ga.elitism = sc.ga.elitism.min(population - 1);
            sc.ga.tail_mean = *tail_mean;
        }
        Method::Gait {
            climbers,
            restart_after,
        } => {
            sc.islands.count = 1;
            sc.islands.strategies = vec![selfplan_island::Strategy::Gait];
            sc.ga.population = (*climbers).max(2);
            sc.ga.tournament = sc.ga.tournament.min(sc.ga.population);
            sc.ga.elitism = sc.ga.elitism.min(sc.ga.population - 1);
            sc.ga.climb_restart_after = *restart_after;
        }
        _ => return Ok(None),
    }
    prepare(sc).map(Some)
}

fn run_one(
    a: &CompareArgs,
    m: &Method,
    seed: u64,
    p: &Prepared,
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
    let run = match m {
        Method::Random => random_search(&p.genes, ga, budget, seed, &mut fresh(), interrupted),
        Method::Rmhc(params) => rmhc(
            &p.genes,
            ga,
            params,
            budget,
            seed,
            &mut fresh(),
            interrupted,
        ),
        Method::Beam { width } => {
            let params = BeamParams {
                width: (*width).max(1),
                threads,
            };
            beam(&p.sim, &p.genes, ga, &params, budget, seed, interrupted)
        }
        Method::BestFirst { stability_weight } => {
            let params = BestFirstParams {
                stability_weight: *stability_weight,
                threads,
                ..BestFirstParams::default()
            };
            best_first(&p.sim, &p.genes, ga, &params, budget, seed, interrupted)
        }
        Method::PaperGa { .. } | Method::Islands { .. } | Method::Gait { .. } => {
            let own = prepared_for(m, p)?;
            let on = own.as_ref().unwrap_or(p);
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
    };
    Ok(row_of(m, seed, run, started.elapsed().as_secs_f64()))
}

/// How a setting did on the tuning seeds, best first: more successes, then fewer modules
/// applied to success (median), then a higher median fitness.
fn tuning_score(rows: &[Row]) -> (u64, f64, f64) {
    let k = rows.iter().filter(|r| r.reached).count() as u64;
    let modules: Vec<f64> = rows
        .iter()
        .filter_map(|r| r.to_success.map(|(_, m)| m as f64))
        .collect();
    let fit: Vec<f64> = rows.iter().map(|r| r.fitness).collect();
    (
        k,
        median(&modules).unwrap_or(f64::INFINITY),
        median(&fit).unwrap_or(f64::NEG_INFINITY),
    )
}

/// The better of two tuning scores (`a` on ties).
fn better(a: (u64, f64, f64), b: (u64, f64, f64)) -> bool {
    b.0 > a.0 || (b.0 == a.0 && (b.1 < a.1 || (b.1 == a.1 && b.2 > a.2)))
}

/// `--tune`: every planner's grid on the tuning seeds; returns the chosen setting of each, in
/// the order of `names`, and writes `tune.csv` as runs end. `None` when interrupted.
fn tune(
    a: &CompareArgs,
    names: &[String],
    p: &Prepared,
    name: &str,
    budget: u64,
    interrupted: &Arc<AtomicBool>,
) -> Result<Option<Vec<Method>>, CompareError> {
    let csv = a.out.join("tune.csv");
    let mut all = Vec::new();
    let mut chosen = Vec::new();
    for n in names {
        let grid = Method::grid(n, a, &p.sc);
        let mut best: Option<(Method, (u64, f64, f64))> = None;
        for m in grid {
            let mut rows = Vec::new();
            for k in 1..=a.tune_seeds {
                if interrupted.load(Ordering::SeqCst) {
                    return Ok(None);
                }
                let r = run_one(a, &m, TUNE_SEED_BASE + k, p, budget, interrupted)?;
                if interrupted.load(Ordering::SeqCst) {
                    return Ok(None);
                }
                rows.push(r);
            }
            let score = tuning_score(&rows);
            crate::outln!(
                "tune {n:>10} {}: {}/{} reached, median modules to success {}",
                m.settings(),
                score.0,
                rows.len(),
                if score.1.is_finite() {
                    format!("{:.0}", score.1)
                } else {
                    "-".into()
                }
            );
            all.extend(rows);
            write(&csv, &csv_rows(name, &all))?;
            if best.as_ref().is_none_or(|(_, b)| better(*b, score)) {
                best = Some((m, score));
            }
        }
        if let Some((m, _)) = best {
            crate::outln!("tune {n:>10}: chose {}", m.settings());
            chosen.push(m);
        }
    }
    Ok(Some(chosen))
}

fn csv_rows(scenario: &str, rows: &[Row]) -> String {
    let mut s = String::from(
        "scenario,method,seed,reached,evaluations_to_success,modules_applied_to_success,evaluations,modules_applied,wall_s,final_fitness,executed,settings\n",
    );
    for r in rows {
        let (e, m) = r
            .to_success
            .map_or((String::new(), String::new()), |(e, m)| {
                (e.to_string(), m.to_string())
            });
        let _ = writeln!(
            s,
            "{scenario},{},{},{},{e},{m},{},{},{:.3},{:.6},{},{}",
            r.method,
            r.seed,
            r.reached,
            r.evaluations,
            r.modules,
            r.wall_s,
            r.fitness,
            r.executed,
            r.settings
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
        "scenario,method,rank,runs,successes,success_rate,wilson_low,wilson_high,median_evaluations_to_success,bootstrap_low,bootstrap_high,median_modules_applied_to_success,modules_bootstrap_low,modules_bootstrap_high,median_wall_s,median_final_fitness,fitness_q1,fitness_q3,paired_seeds,p_modules_vs_islands,p_evaluations_vs_islands,p_fitness_vs_islands,settings\n",
    );
    let mut plot = Vec::new();
    let mut lines: Vec<((u64, f64), String)> = Vec::new();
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
        let mboot = bootstrap_median(&modules, 2000, 1);
        // Paired by seed against the default; a failure counts as worse than any success.
        let pairs: Vec<(&Row, &Row)> = rs
            .iter()
            .filter_map(|r| base.iter().find(|b| b.seed == r.seed).map(|b| (*r, *b)))
            .collect();
        let (pm, pe, pf) = if m == DEFAULT || pairs.is_empty() {
            (None, None, None)
        } else {
            let paired = |cost: &dyn Fn(&Row) -> f64| {
                let x: Vec<f64> = pairs.iter().map(|(r, _)| cost(r)).collect();
                let y: Vec<f64> = pairs.iter().map(|(_, b)| cost(b)).collect();
                wilcoxon_signed_rank(&x, &y).p
            };
            (
                Some(paired(&|r| {
                    r.to_success.map_or(f64::INFINITY, |(_, m)| m as f64)
                })),
                Some(paired(&|r| {
                    r.to_success.map_or(f64::INFINITY, |(e, _)| e as f64)
                })),
                Some(paired(&|r| r.fitness)),
            )
        };
        let settings = {
            let mut all: Vec<&str> = rs.iter().map(|r| r.settings.as_str()).collect();
            all.dedup();
            all.join(" | ")
        };
        let line = format!(
            "{k},{:.4},{lo:.4},{hi:.4},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            if n > 0 { k as f64 / n as f64 } else { 0.0 },
            fmt(median(&evals)),
            fmt(boot.map(|b| b.0)),
            fmt(boot.map(|b| b.1)),
            fmt(median(&modules)),
            fmt(mboot.map(|b| b.0)),
            fmt(mboot.map(|b| b.1)),
            fmt(median(&walls)),
            fmt(median(&fit)),
            fmt(quantile(&fit, 0.25)),
            fmt(quantile(&fit, 0.75)),
            pairs.len(),
            fmt(pm),
            fmt(pe),
            fmt(pf),
            settings,
        );
        lines.push((
            (k, median(&modules).unwrap_or(f64::INFINITY)),
            format!("{scenario},{m},{{rank}},{n},{line}"),
        ));
        plot.push(pictures::MethodResult {
            name: m.clone(),
            rate: if n > 0 { k as f64 / n as f64 } else { 0.0 },
            low: lo,
            high: hi,
            to_success: modules,
            runs: rs.len(),
        });
    }
    // Ranked by successes, then by modules applied to success (the simulator's work).
    let mut order: Vec<usize> = (0..lines.len()).collect();
    order.sort_by(|&a, &b| {
        let (x, y) = (lines[a].0, lines[b].0);
        y.0.cmp(&x.0).then(x.1.total_cmp(&y.1)).then(a.cmp(&b))
    });
    let mut rank = vec![0; lines.len()];
    for (r, &i) in order.iter().enumerate() {
        rank[i] = r + 1;
    }
    for (i, (_, l)) in lines.iter().enumerate() {
        let _ = writeln!(s, "{}", l.replacen("{rank}", &rank[i].to_string(), 1));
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
    if a.gait_climbers < 2 || a.gait_climbers > crate::limits::MAX_CLIMBERS {
        return Err(flag(
            "--gait-climbers",
            format!("must be within 2..={MAX_CLIMBERS} (one island of that population)"),
        ));
    }
    if !(a.stability_weight.is_finite() && (0.0..=1.0e6).contains(&a.stability_weight)) {
        return Err(flag(
            "--stability-weight",
            format!(
                "{}: must be a finite number within 0..=1e6",
                a.stability_weight
            ),
        ));
    }
    if a.tune && !(1..=100).contains(&a.tune_seeds) {
        return Err(flag("--tune-seeds", "must be within 1..=100"));
    }
    let mut sc = Scenario::load(&a.scenario)?;
    let budget = a.budget.or(sc.stop.max_evaluations).unwrap_or(320_000);
    files::make_out_dir(&a.out).map_err(CompareError::Output)?;
    budget_only(&mut sc, budget);
    let p = prepare(sc)?;
    let name = p.sc.name.clone();
    let csv = a.out.join("compare.csv");
    if a.summarise_only {
        let rows = read_rows(&csv, &name)?;
        summarise(&name, &methods, &rows, a, budget, &csv)?;
        return Ok(Exit::Success);
    }
    let mut rows = Vec::new();
    crate::outln!(
        "compare {name}: {} planner(s) x {} seed(s), budget {budget} evaluations each{}",
        methods.len(),
        a.seeds,
        if a.tune {
            format!(
                ", tuned first on seeds {}..={} ({TUNE_SETTINGS} settings each)",
                TUNE_SEED_BASE + 1,
                TUNE_SEED_BASE + a.tune_seeds
            )
        } else {
            String::new()
        }
    );
    let chosen = if a.tune {
        match tune(a, &methods, &p, &name, budget, interrupted)? {
            Some(c) => c,
            None => {
                crate::errln!(
                    "selfplan: compare interrupted while tuning: tune.csv has the runs that ended"
                );
                return Ok(Exit::NotReached);
            }
        }
    } else {
        methods
            .iter()
            .filter_map(|n| Method::of_flags(n, a, &p.sc))
            .collect()
    };
    'runs: for seed in 1..=a.seeds {
        for m in &chosen {
            if interrupted.load(Ordering::SeqCst) {
                break 'runs;
            }
            let r = run_one(a, m, seed, &p, budget, interrupted)?;
            if interrupted.load(Ordering::SeqCst) {
                // A run cut short is not a run of the budget: it is left out.
                break 'runs;
            }
            crate::outln!(
                "{:>10} seed {seed:>3}: {} after {} evaluations ({} modules), {:.2} s, best fitness {:.3}",
                m.name(),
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
