//! The JSON plan file `selfplan plan` writes and `selfplan verify` reads.

use crate::run::error::SearchError;
use crate::run::outcome::Outcome;
pub use crate::run::outcome::{Faults, IncrementalFigures, NetFaults};
use crate::run::prepared::Prepared;
use selfplan_island::StopReason;
use selfplan_proto::{Evaluation, Inventory, ModuleId, Stop};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What `selfplan plan` writes.
#[derive(Clone, Debug, Serialize)]
pub struct PlanFile {
    pub scenario: ScenarioRef,
    pub seed: u64,
    /// False when the search was interrupted before a stopping rule held.
    pub finished: bool,
    pub stop_reason: String,
    pub islands: u32,
    pub reduced_inventory: Vec<u16>,
    /// The library's gaits and macros the search had (`plan --library`); the plan spells them
    /// out as their modules.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub library: Vec<LibraryMacro>,
    /// The plan's module ids (the paper's numbers).
    pub plan: Vec<u16>,
    /// Modules executed before the goal or the first violation.
    pub executed: u32,
    pub fitness: f64,
    pub reached: bool,
    pub energy: f64,
    pub distance: f64,
    pub stop: Option<Stop>,
    /// Plans assessed by the search (simulated or known from a parent).
    pub evaluations: u64,
    /// Plans actually simulated.
    pub simulations: u64,
    /// Modules simulated for the accepted results up to the stopping generation (executed,
    /// plus the one that stopped each plan): the measure of simulation work, the same for every
    /// run of a seed in deterministic mode (islands that ran past the stop are not counted).
    pub modules_simulated: u64,
    pub generations: u64,
    pub wall_seconds: f64,
    /// Whether the final plan was re-simulated and matched the search's figures.
    pub verified: bool,
    /// `deterministic` or `async` (island processes), or `in-process`.
    pub mode: String,
    /// Sim-worker processes (0 in-process).
    pub workers: u32,
    /// The run's name (its iceoryx2 services are `selfplan/<run>/...`).
    pub run: Option<String>,
    /// Island of the best plan.
    pub best_island: Option<u32>,
    /// Faults met and migration counts (island processes only).
    pub faults: Option<Faults>,
    /// What incremental evaluation saved.
    pub incremental: IncrementalFigures,
    /// Where the wall time went around the search.
    pub timing: Timing,
    /// Set by `selfplan replan`: the plan this one continues after the modules the robot had
    /// executed of it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub replanned_from: Option<ReplannedFrom>,
    /// Set by `plan --start-state`: where the robot stood instead of the scenario's start
    /// (`verify` replays the plan from there).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub start_state: Option<selfplan_sim::StartState>,
}

/// The old plan of a re-planned one.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, serde::Deserialize)]
pub struct ReplannedFrom {
    /// The old plan file, as given.
    pub plan: String,
    /// The SHA-256 of the old plan file.
    pub sha256: String,
    /// Modules of it the robot had executed: the first modules of this plan.
    pub executed: usize,
}

/// Seconds from the start of `selfplan plan` (its first instruction) to its milestones.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Timing {
    /// Scenario loaded, processes started, first generation of some island completed.
    pub first_generation_s: Option<f64>,
    /// The stop decided (the goal reached, a budget spent).
    pub decided_s: Option<f64>,
    /// From the decision to the plan ready to write: processes stopped, the plan simulated again.
    pub decided_to_plan_s: Option<f64>,
}

/// The scenario a plan belongs to.
#[derive(Clone, Debug, Serialize)]
pub struct ScenarioRef {
    pub name: String,
    pub path: String,
    pub sha256: String,
}

/// Why a plan file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum PlanFileError {
    #[error("cannot read {path}")]
    Read {
        path: PathBuf,
        source: crate::formats::files::InputError,
    },
    #[error("{path}: not JSON: {message}")]
    Json { path: PathBuf, message: String },
    #[error("{path}: not a start state (body_position, body_rpy, feet, energy): {message}")]
    StartState { path: PathBuf, message: String },
    #[error(
        "{path}: planned from a measured start (start_state), not the scenario's start: the replay starts at the scenario's"
    )]
    MeasuredStart { path: PathBuf },
    #[error("{path}: key `plan` is missing or not an array of module ids")]
    NoPlan { path: PathBuf },
    #[error("{path}: plan[{index}] = {value}: not a module id of the inventory")]
    BadId {
        path: PathBuf,
        index: usize,
        value: String,
    },
}

/// What a plan file says when read back.
#[derive(Debug, Clone, PartialEq)]
pub struct ReadPlan {
    pub ids: Vec<ModuleId>,
    /// The SHA-256 of the scenario the plan was made for, if the file says.
    pub scenario_sha256: Option<String>,
    /// The SHA-256 of the file itself.
    pub file_sha256: String,
    /// Where the plan starts, when not at the scenario's start (`plan --start-state`).
    pub start_state: Option<selfplan_sim::StartState>,
}

/// The keys of a plan file that are read back; a key given twice is refused (serde's derived
/// reader does), others are ignored.
#[derive(serde::Deserialize)]
struct PlanDoc {
    plan: Option<Vec<serde_json::Value>>,
    scenario: Option<ScenarioDoc>,
    start_state: Option<selfplan_sim::StartState>,
}

#[derive(serde::Deserialize)]
struct ScenarioDoc {
    sha256: Option<String>,
}

/// Reads a start state file (`plan --start-state`): JSON with `body_position`, `body_rpy`,
/// `feet` and optionally `energy` ([`selfplan_sim::StartState`]); unknown keys are refused.
/// Whether the robot can stand so is the simulator's check, when it is built.
pub fn read_start_state(path: &Path) -> Result<selfplan_sim::StartState, PlanFileError> {
    let text =
        crate::formats::files::read_input_text(path, crate::formats::files::FileKind::StartState)
            .map_err(|source| PlanFileError::Read {
            path: path.into(),
            source,
        })?;
    serde_json::from_str(&text).map_err(|e| PlanFileError::StartState {
        path: path.into(),
        message: e.to_string(),
    })
}

/// [`read_plan_ids`] for a replay from the scenario's start (`physics`): a plan made from a
/// measured start (`plan --start-state`) is refused, as it does not start there.
pub fn read_replayed_plan(
    path: &Path,
    inventory: &Inventory,
) -> Result<Vec<ModuleId>, PlanFileError> {
    let read = read_plan(path, inventory)?;
    match read.start_state {
        Some(_) => Err(PlanFileError::MeasuredStart { path: path.into() }),
        None => Ok(read.ids),
    }
}

/// Reads the `plan` array of a plan file and checks every id against `inventory`.
pub fn read_plan_ids(path: &Path, inventory: &Inventory) -> Result<Vec<ModuleId>, PlanFileError> {
    read_plan(path, inventory).map(|r| r.ids)
}

/// Reads a plan file: its `plan` array, every id checked against `inventory`, and the hash of
/// the scenario it was made for.
pub fn read_plan(path: &Path, inventory: &Inventory) -> Result<ReadPlan, PlanFileError> {
    let text = crate::formats::files::read_input_text(path, crate::formats::files::FileKind::Plan)
        .map_err(|source| PlanFileError::Read {
            path: path.into(),
            source,
        })?;
    let doc: PlanDoc = serde_json::from_str(&text).map_err(|e| PlanFileError::Json {
        path: path.into(),
        message: e.to_string(),
    })?;
    let arr = doc
        .plan
        .ok_or_else(|| PlanFileError::NoPlan { path: path.into() })?;
    let ids = arr
        .iter()
        .enumerate()
        .map(|(index, v)| {
            let id = v.as_u64().and_then(|n| u16::try_from(n).ok()).map(ModuleId);
            match id {
                Some(id) if inventory.contains(id) => Ok(id),
                _ => Err(PlanFileError::BadId {
                    path: path.into(),
                    index,
                    value: v.to_string(),
                }),
            }
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(ReadPlan {
        ids,
        start_state: doc.start_state,
        scenario_sha256: doc.scenario.and_then(|s| s.sha256),
        file_sha256: crate::formats::scenario::sha256_hex(text.as_bytes()),
    })
}

/// A library entry a search had, as the plan file names it.
#[derive(Clone, Debug, Serialize)]
pub struct LibraryMacro {
    pub name: String,
    pub modules: Vec<u16>,
}

/// The whole plan of a search (the executed prefix first, when re-planning) simulated again
/// from the start: the plan file's figures, never the search's claim.
#[derive(Debug, Clone)]
pub struct Checked {
    pub whole: Vec<ModuleId>,
    pub check: Evaluation,
    /// Whether the re-simulation gave the search's bits.
    pub verified: bool,
}

/// When a plan's milestones were reached, for its figures.
#[derive(Debug, Clone, Copy)]
pub struct Times {
    /// The command started.
    pub started: Instant,
    /// The search ended (its outcome in hand).
    pub searched: Instant,
    /// The plan was checked and ready to write.
    pub ready: Instant,
}

/// Re-simulates the best plan of `outcome` on `p` from the start (never trust a fitness we did
/// not just compute) and compares it bit for bit with the search's figures.
pub fn check_best(p: &Prepared, outcome: &Outcome) -> Result<Checked, SearchError> {
    let Some(best) = &outcome.best else {
        return Err(SearchError::NoPlan);
    };
    let prefix = &p.recipe.prefix;
    let whole: Vec<ModuleId> = prefix.iter().chain(&best.plan).copied().collect();
    let check = p
        .recipe
        .from_start()
        .build()
        .map_err(|source| SearchError::Simulator {
            path: p.sc.path.clone(),
            source,
        })?
        .evaluate(&whole);
    let verified = check.same_bits_after(&best.eval, prefix.len());
    if p.library.is_empty() {
        return Ok(Checked {
            whole,
            check,
            verified,
        });
    }
    // A library's macros spelled out as their modules, simulated again on the scenario alone:
    // the same pose at the end, so the same fitness, energy, distance and goal (the executed
    // count and a stop's index count primitive modules now).
    let spelled: Vec<ModuleId> = whole
        .iter()
        .flat_map(|g| {
            p.library
                .iter()
                .find(|m| m.id == *g)
                .map_or_else(|| vec![*g], |m| m.modules.clone())
        })
        .collect();
    let mut plain = p.recipe.from_start();
    plain
        .macros
        .retain(|m| !p.library.iter().any(|l| l.id == m.id));
    let again = plain
        .build()
        .map_err(|source| SearchError::Simulator {
            path: p.sc.path.clone(),
            source,
        })?
        .evaluate(&spelled);
    Ok(Checked {
        whole: spelled,
        verified: verified && again.same_end(&check),
        check: again,
    })
}

impl PlanFile {
    /// The plan file of a search's outcome on `p` (started at `started`), its best plan
    /// checked by [`check_best`], as of now.
    pub fn of_search(
        p: Prepared,
        seed: u64,
        outcome: Outcome,
        started: Instant,
        replanned_from: Option<ReplannedFrom>,
    ) -> Result<PlanFile, SearchError> {
        let searched = Instant::now();
        let checked = check_best(&p, &outcome)?;
        let times = Times {
            started,
            searched,
            ready: Instant::now(),
        };
        Ok(PlanFile::of(
            &p,
            seed,
            outcome,
            checked,
            times,
            replanned_from,
        ))
    }

    /// The plan file of a search's outcome on `p` with its checked best plan: a pure mapping.
    pub fn of(
        p: &Prepared,
        seed: u64,
        outcome: Outcome,
        checked: Checked,
        times: Times,
        replanned_from: Option<ReplannedFrom>,
    ) -> PlanFile {
        let sc = &p.sc;
        let Checked {
            whole,
            check,
            verified,
        } = checked;
        let since = |t: Instant| t.saturating_duration_since(times.started).as_secs_f64();
        let timing = Timing {
            first_generation_s: outcome.first_generation.map(since),
            decided_s: outcome.decided.map(since),
            decided_to_plan_s: outcome
                .decided
                .map(|t| times.ready.saturating_duration_since(t).as_secs_f64()),
        };
        PlanFile {
            scenario: ScenarioRef {
                name: sc.name.clone(),
                path: sc.path.display().to_string(),
                sha256: sc.sha256.clone(),
            },
            seed,
            finished: outcome.reason != StopReason::Interrupted,
            stop_reason: format!("{:?}", outcome.reason).to_lowercase(),
            islands: outcome.islands,
            reduced_inventory: p
                .genes
                .iter()
                .filter(|g| !p.library.iter().any(|m| m.id == **g))
                .map(|g| g.get())
                .collect(),
            library: p
                .library
                .iter()
                .map(|m| LibraryMacro {
                    name: m.name.clone(),
                    modules: m.modules.iter().map(|x| x.get()).collect(),
                })
                .collect(),
            plan: whole.iter().map(|g| g.get()).collect(),
            executed: check.executed,
            fitness: check.fitness,
            reached: check.reached,
            energy: check.energy,
            distance: check.distance,
            stop: check.stop.clone(),
            evaluations: outcome.evaluations,
            simulations: outcome.simulations,
            modules_simulated: outcome.modules,
            generations: outcome.generations,
            wall_seconds: since(times.searched),
            verified,
            mode: outcome.mode,
            workers: outcome.workers,
            run: outcome.run,
            best_island: outcome.best_island,
            faults: outcome.faults,
            incremental: outcome.incremental,
            timing,
            replanned_from,
            start_state: p.sc.start_state.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::outcome::IncrementalFigures;
    use selfplan_island::Member;
    use std::time::Duration;

    fn step() -> Prepared {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/step-5in.toml");
        let sc = crate::formats::scenario::Scenario::load(Path::new(path)).expect("scenario");
        crate::run::prepared::prepare(sc).expect("prepared")
    }

    fn outcome(best: Member) -> Outcome {
        Outcome {
            islands: 1,
            history: vec![best.eval.fitness],
            improvements: Vec::new(),
            first_success: None,
            best: Some(best),
            best_island: Some(0),
            reason: StopReason::Generations,
            generations: 1,
            evaluations: 40,
            simulations: 40,
            modules: 80,
            mode: "in-process".into(),
            workers: 0,
            run: None,
            faults: None,
            incremental: IncrementalFigures::default(),
            first_generation: None,
            decided: None,
        }
    }

    #[test]
    fn the_best_plan_is_checked_bit_for_bit_and_the_file_is_a_pure_mapping() {
        let p = step();
        let plan: Vec<ModuleId> = [1, 401, 301, 2, 201, 101].map(ModuleId).to_vec();
        let eval = p.sim.evaluate(&plan);
        let honest = outcome(Member {
            plan: plan.clone(),
            eval: eval.clone(),
        });
        let checked = check_best(&p, &honest).expect("checked");
        assert!(checked.verified);
        let mut claim = eval.clone();
        claim.fitness = f64::from_bits(claim.fitness.to_bits() + 1);
        let lying = outcome(Member { plan, eval: claim });
        assert!(!check_best(&p, &lying).expect("checked").verified);
        let t0 = Instant::now();
        let times = Times {
            started: t0,
            searched: t0 + Duration::from_millis(1500),
            ready: t0 + Duration::from_millis(1600),
        };
        let a = PlanFile::of(&p, 3, honest.clone(), checked.clone(), times, None);
        let b = PlanFile::of(&p, 3, honest, checked, times, None);
        assert_eq!(
            format!("{a:?}"),
            format!("{b:?}"),
            "the same inputs, the same file"
        );
        assert_eq!(a.wall_seconds, 1.5);
        assert_eq!(a.fitness.to_bits(), eval.fitness.to_bits());
        assert!(a.verified && a.finished);
    }

    #[test]
    fn an_outcome_without_a_plan_has_no_plan_file() {
        let p = step();
        let mut o = outcome(Member {
            plan: vec![ModuleId(1)],
            eval: p.sim.evaluate(&[ModuleId(1)]),
        });
        o.best = None;
        assert!(matches!(check_best(&p, &o), Err(SearchError::NoPlan)));
    }
}
