//! The plain settings a search runs by ([`RunPlan`]) and [`resolve`], the one place where the
//! flags, the scenario and the run file become them: every flag is checked against its bound
//! ([`crate::limits`]), and so is the scenario key it overrides, each error naming the flag or
//! the key, its value and the allowed range. Pure: no files are read or written here (the
//! caller checks output paths and loads the run file), and the machine's cores are the
//! caller's to fill in where a count is left open. A checkpoint keeps a [`RunPlan`], not the
//! command line.

use crate::formats::runfile::RunFile;
use crate::formats::scenario::Scenario;
use crate::limits::{MAX_DEADLINE_S, MAX_INTERVAL, MAX_MIGRANTS, MAX_STATE_MIB, MAX_TRIES};
use crate::run::error::{SearchError, bad};
use crate::run::flags::SearchFlags;
use selfplan_island::MigrationPolicy;
use selfplan_sim::IncrementalSpec;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// How a search runs, resolved and checked.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunPlan {
    /// Islands over the run (every host's).
    pub islands: u32,
    pub migration: MigrationPolicy,
    /// How plans are evaluated (kept states, their memory, the check of resumed results).
    pub incremental: IncrementalSpec,
    pub mode: Mode,
    /// Checkpoints to write, if any.
    pub checkpoint: Option<CheckpointAt>,
    /// The evaluation budget in place of the scenario's `[stop] max_evaluations`
    /// (`--max-evaluations`).
    #[serde(default)]
    pub max_evaluations: Option<u64>,
}

/// In this process, or on island and sim-worker processes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Mode {
    /// Every island in this process, evaluated on `threads` threads (`None`: the cores).
    InProcess {
        threads: Option<usize>,
    },
    Processes(Processes),
}

/// The settings of a run on processes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Processes {
    /// Sim-workers of this host (`None`: the machine's cores; with a run file, its hosts').
    pub workers: Option<u32>,
    /// Migration at generation barriers (the same plan for a seed); `false`: asynchronous.
    pub deterministic: bool,
    /// The run's name (`None`: a unique one at start).
    pub run: Option<String>,
    /// Where islands write their logs.
    pub log_dir: Option<PathBuf>,
    pub worker_deadline_s: f64,
    pub island_deadline_s: Option<f64>,
    pub max_tries: u32,
    /// Fault injection for tests.
    pub crash_modulo: Option<u64>,
    /// Across the hosts of this run file.
    pub cluster: Option<PathBuf>,
}

/// Where and how often a search saves itself.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CheckpointAt {
    pub path: PathBuf,
    /// Generations between checkpoints.
    pub every: u64,
}

impl RunPlan {
    /// Whether the islands run in this process.
    pub fn in_process(&self) -> bool {
        matches!(self.mode, Mode::InProcess { .. })
    }
}

/// Checks `v` within the flag's bound of the table.
fn within_bound(b: &crate::limits::Bound, v: u64) -> Result<(), SearchError> {
    within(b.flag, v, b.lo, b.hi)
}

/// Checks `v` within `[lo, hi]`, naming `what` (a flag or a scenario key).
fn within(what: &str, v: u64, lo: u64, hi: u64) -> Result<(), SearchError> {
    if (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(bad(format!("{what} {v}: must be within [{lo}, {hi}]")))
    }
}

/// Checks a number of seconds within (0, [`MAX_DEADLINE_S`]].
fn seconds(flag: &str, s: f64) -> Result<(), SearchError> {
    if s.is_finite() && s > 0.0 && s <= MAX_DEADLINE_S {
        Ok(())
    } else {
        Err(bad(format!(
            "--{flag} {s}: must be a number of seconds within (0, {MAX_DEADLINE_S}]"
        )))
    }
}

/// The flags' values against their bounds, before anything is combined.
fn check_flags(flags: &SearchFlags) -> Result<(), SearchError> {
    use crate::limits::{INTERVAL, ISLANDS, THREADS, WORKERS};
    if let Some(n) = flags.islands {
        within_bound(&ISLANDS, n.into())?;
    }
    if let Some(n) = flags.workers {
        within_bound(&WORKERS, n.into())?;
    }
    if let Some(n) = flags.threads {
        within_bound(&THREADS, n as u64)?;
    }
    if let Some(n) = flags.migration_interval {
        within_bound(&INTERVAL, n)?;
    }
    if let Some(n) = flags.max_evaluations {
        within("--max-evaluations", n, 1, u64::MAX)?;
    }
    within("--max-tries", flags.max_tries.into(), 1, MAX_TRIES.into())?;
    within("--state-memory", flags.state_memory, 1, MAX_STATE_MIB)?;
    if let Some(m) = flags.fault_crash_modulo {
        within("--fault-crash-modulo", m, 1, u64::MAX)?;
    }
    seconds("worker-deadline", flags.worker_deadline)?;
    if let Some(s) = flags.island_deadline {
        seconds("island-deadline", s)?;
    }
    if let Some(r) = &flags.run
        && !valid_run_name(r)
    {
        return Err(bad(format!(
            "--run {r:?}: use 1 to 64 letters, digits, '-' or '_'"
        )));
    }
    Ok(())
}

/// The plain settings `flags` give on `sc` (across the hosts of `cluster`, loaded by the caller
/// from `flags.cluster`): every flag and the scenario key it overrides checked, the migration
/// policy built. Exit 2 ([`SearchError::BadInput`]) for anything that does not fit.
pub fn resolve(
    flags: &SearchFlags,
    sc: &Scenario,
    cluster: Option<&RunFile>,
) -> Result<RunPlan, SearchError> {
    check_flags(flags)?;
    match (&flags.cluster, cluster) {
        (Some(path), Some(rf)) => {
            if flags.in_process {
                return Err(bad(
                    "--cluster and --in-process: a run across hosts uses processes".into(),
                ));
            }
            if flags.workers.is_some() {
                return Err(bad(format!(
                    "--workers with --cluster: each host's workers are set in {}",
                    path.display()
                )));
            }
            if let Some(n) = flags.islands
                && n != rf.islands()
            {
                return Err(bad(format!(
                    "--islands {n}: {} has {} islands over its hosts",
                    path.display(),
                    rf.islands()
                )));
            }
        }
        (None, None) => {}
        (Some(path), None) => {
            return Err(bad(format!(
                "--cluster {}: the run file was not loaded",
                path.display()
            )));
        }
        (None, Some(_)) => {
            return Err(bad("a run file without --cluster".into()));
        }
    }
    let islands = cluster
        .map(RunFile::islands)
        .or(flags.islands)
        .unwrap_or(sc.islands.count);
    let mut layout = sc.islands.clone();
    if let Some(t) = &flags.topology {
        layout.topology.clone_from(t);
    }
    if let Some(e) = &flags.edges {
        layout.edges = parse_edges(e)?;
        if flags.topology.is_none() {
            layout.topology = "edges".into();
        }
    }
    if let Some(i) = flags.migration_interval {
        layout.interval = i;
    }
    // The migrants, from the flag or the scenario, bounded alike.
    let population = sc.ga.population;
    let most = MAX_MIGRANTS.min(population);
    let (what, n) = match flags.migrants {
        Some(m) => ("--migrants".to_string(), m),
        None => (
            format!("{}: islands.migrants =", sc.path.display()),
            layout.migrants,
        ),
    };
    if n > most {
        return Err(bad(format!(
            "{what} {n}: must be within [0, {most}] (at most the population, {population}, and {MAX_MIGRANTS})"
        )));
    }
    layout.migrants = n;
    if flags.migration_interval.is_none() {
        within(
            &format!("{}: islands.interval =", sc.path.display()),
            layout.interval,
            1,
            MAX_INTERVAL,
        )?;
    }
    let migration = layout
        .policy(islands)
        .map_err(|(k, v, why)| bad(format!("{}: {k} = {v}: {why}", sc.path.display())))?;
    let checkpoint = match &flags.checkpoint {
        Some(path) => {
            if flags.checkpoint_every == 0 {
                return Err(bad(
                    "--checkpoint-every 0: give at least 1 generation".into()
                ));
            }
            if islands > 1 && !flags.checkpoint_every.is_multiple_of(migration.interval) {
                return Err(bad(format!(
                    "--checkpoint-every {}: checkpoints are taken at migration barriers, so it must be a multiple of the migration interval, {}",
                    flags.checkpoint_every, migration.interval
                )));
            }
            Some(CheckpointAt {
                path: path.clone(),
                every: flags.checkpoint_every,
            })
        }
        None => None,
    };
    let mode = if flags.in_process {
        Mode::InProcess {
            threads: flags.threads,
        }
    } else {
        Mode::Processes(Processes {
            workers: flags.workers,
            deterministic: !flags.asynchronous,
            run: flags.run.clone(),
            log_dir: flags.log.clone(),
            worker_deadline_s: flags.worker_deadline,
            island_deadline_s: flags.island_deadline,
            max_tries: flags.max_tries,
            crash_modulo: flags.fault_crash_modulo,
            cluster: flags.cluster.clone(),
        })
    };
    Ok(RunPlan {
        islands,
        migration,
        incremental: flags.incremental(),
        mode,
        checkpoint,
        max_evaluations: flags.max_evaluations,
    })
}

/// `0-1,1-2` as edges.
fn parse_edges(text: &str) -> Result<Vec<[u32; 2]>, SearchError> {
    let edges = text
        .split(',')
        .filter(|p| !p.trim().is_empty())
        .map(|p| {
            let (a, b) = p
                .trim()
                .split_once('-')
                .ok_or_else(|| bad(format!("--edges {text}: {p:?} is not FROM-TO")))?;
            let n = |x: &str| {
                x.trim()
                    .parse::<u32>()
                    .map_err(|e| bad(format!("--edges {text}: {x:?}: {e}")))
            };
            Ok([n(a)?, n(b)?])
        })
        .collect::<Result<Vec<_>, SearchError>>()?;
    if edges.is_empty() {
        return Err(bad(format!(
            "--edges {text:?}: no FROM-TO edge (give at least one, e.g. 0-1,1-0)"
        )));
    }
    Ok(edges)
}

/// A run name: 1 to 64 letters, digits, '-' or '_' (it names shared-memory services).
pub fn valid_run_name(r: &str) -> bool {
    (1..=64).contains(&r.len())
        && r.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser as _;

    #[derive(clap::Parser)]
    struct Cli {
        #[command(flatten)]
        flags: SearchFlags,
    }

    fn step() -> Scenario {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/step-5in.toml");
        Scenario::load(std::path::Path::new(path)).expect("the shipped scenario")
    }

    #[test]
    fn the_default_flags_resolve_to_the_scenarios_settings() {
        let sc = step();
        let plan = resolve(&SearchFlags::default(), &sc, None).expect("resolves");
        assert_eq!(plan.islands, sc.islands.count);
        assert_eq!(plan.migration.count, sc.islands.migrants);
        assert!(!plan.in_process());
        assert!(plan.checkpoint.is_none());
    }

    #[test]
    fn every_ranged_flag_is_refused_out_of_range_naming_the_flag() {
        let sc = step();
        let cases: [(&[&str], &str); 13] = [
            (&["--islands", "10000"], "--islands 10000"),
            (&["--max-evaluations", "0"], "--max-evaluations 0"),
            (&["--islands", "0"], "--islands 0"),
            (&["--workers", "1000"], "--workers 1000"),
            (&["--migrants", "100000000"], "--migrants 100000000"),
            (&["--migrants", "41"], "--migrants 41"),
            (&["--migration-interval", "0"], "--migration-interval 0"),
            (&["--worker-deadline", "1e300"], "--worker-deadline"),
            (&["--worker-deadline", "2e19"], "--worker-deadline"),
            (&["--worker-deadline=-1"], "--worker-deadline"),
            (&["--island-deadline", "0"], "--island-deadline"),
            (&["--max-tries", "0"], "--max-tries 0"),
            (&["--run", "a/b"], "--run"),
        ];
        for (args, named) in cases {
            let argv = std::iter::once("selfplan").chain(args.iter().copied());
            let flags = Cli::try_parse_from(argv).expect("parses").flags;
            let e = resolve(&flags, &sc, None).expect_err(named);
            assert!(matches!(e, SearchError::BadInput(_)), "{e}");
            assert!(e.to_string().contains(named), "{named}: {e}");
            assert_eq!(e.exit(), selfplan_proto::Exit::BadInput);
        }
        assert!(parse_edges("").is_err());
        assert!(parse_edges(",,,").is_err());
        assert_eq!(
            parse_edges("0-1, 1-0").expect("edges"),
            vec![[0, 1], [1, 0]]
        );
    }

    #[test]
    fn max_evaluations_replaces_the_scenarios_budget_only_when_given() {
        let sc = step();
        assert_eq!(
            resolve(&SearchFlags::default(), &sc, None)
                .expect("resolves")
                .max_evaluations,
            None
        );
        let flags = Cli::try_parse_from(["selfplan", "--max-evaluations", "500"])
            .expect("parses")
            .flags;
        assert_eq!(
            resolve(&flags, &sc, None)
                .expect("resolves")
                .max_evaluations,
            Some(500)
        );
    }

    #[test]
    fn a_scenario_key_is_bounded_as_its_flag() {
        let mut sc = step();
        sc.islands.migrants = sc.ga.population + 1;
        let e = resolve(&SearchFlags::default(), &sc, None).expect_err("too many migrants");
        assert!(e.to_string().contains("islands.migrants"), "{e}");
        sc.islands.migrants = 100_000_000;
        assert!(resolve(&SearchFlags::default(), &sc, None).is_err());
        // The flag, within bounds, overrides the key.
        let flags = SearchFlags {
            migrants: Some(2),
            ..SearchFlags::default()
        };
        assert_eq!(
            resolve(&flags, &sc, None)
                .expect("resolves")
                .migration
                .count,
            2
        );
    }

    #[test]
    fn checkpoints_are_taken_at_barriers() {
        let sc = step();
        let flags = SearchFlags {
            checkpoint: Some("ck".into()),
            checkpoint_every: sc.islands.interval + 1,
            ..SearchFlags::default()
        };
        if sc.islands.interval > 1 {
            assert!(resolve(&flags, &sc, None).is_err());
        }
        let flags = SearchFlags {
            checkpoint_every: 0,
            ..flags
        };
        assert!(resolve(&flags, &sc, None).is_err());
    }
}
