//! The closed loop of `selfplan physics --replan-every K`, as the paper means re-planning on
//! board: the robot executes K modules of its plan in MuJoCo, reads where it stands (body pose,
//! footholds), traces the rest of its plan from there (kept when it still reaches the goal in our
//! model) or plans the rest from there (the search of `plan --start-state`, warm-started with
//! it), and goes on, until a plan's last module has run. Each segment is a replay of its own (`DIR/segment-NNN/`) that
//! goes on from MuJoCo's state where the last one left it.

use crate::formats::mjcf::{MjcfServos, mjcf_model};
use crate::formats::physics::{PhysicsSettings, replay_input};
use crate::formats::scenario::Scenario;
use crate::formats::trace::trace_plan;
use crate::process::replay::{ReplayError, run_replay};
use crate::run::error::SearchError;
use crate::run::flags::SearchFlags;
use crate::run::view::QuietView;
use selfplan_proto::ModuleId;
use selfplan_sim::StartState;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

/// What a closed loop runs.
#[derive(Debug)]
pub struct ClosedLoop<'a> {
    pub scenario: Scenario,
    /// The first plan, from the scenario's start.
    pub plan: Vec<ModuleId>,
    /// Modules executed in physics between re-plans.
    pub every: usize,
    /// The re-plans' master seed.
    pub seed: u64,
    /// How the re-plans search (in process, quiet, the scenario's stop rules).
    pub flags: SearchFlags,
    pub settings: PhysicsSettings,
    pub servos: MjcfServos,
    /// A Python with `mujoco`, and the replay tool's text.
    pub python: PathBuf,
    pub tool: &'a str,
    pub out: PathBuf,
}

/// One segment: the modules replayed, its verdict, and the re-plan that followed.
#[derive(Clone, Debug, Serialize)]
pub struct Segment {
    /// 0-based.
    pub index: usize,
    /// Modules of this segment's plan executed in physics (the first `every`, or the rest).
    pub modules: usize,
    /// Modules of this segment's plan, and how many our model executes of them from here.
    pub plan_modules: usize,
    pub model_executed: u32,
    /// The replay's verdict of the segment (`held` or `not held`) and its first departure.
    pub verdict: String,
    pub cause: Option<String>,
    pub detail: Option<String>,
    /// The replay's report.
    pub physics: PathBuf,
    /// Where the segment's plan started (none: the scenario's start), and how many of its
    /// modules had run before the segment (going on open loop).
    pub start: Option<StartState>,
    pub after_modules: usize,
    /// The evaluations of the search that planned the segment (0 for the first plan, 1 for
    /// the rest of the last one kept).
    pub evaluations: u64,
}

/// The closed loop's report (`DIR/closed-loop.json`).
#[derive(Clone, Debug, Serialize)]
pub struct LoopReport {
    /// `held` when every segment held and the last reached the goal, else `not held`.
    pub verdict: String,
    pub cause: Option<String>,
    pub detail: Option<String>,
    pub replan_every: usize,
    /// Segments after which the rest of the plan still reached the goal from where the robot
    /// stood, and was kept; searches run after the others.
    pub kept: usize,
    /// Segments after which where the robot stood could not be planned from (a start our model
    /// refuses, or no plan found from it): the plan went on open loop.
    pub open_loop: usize,
    /// Searches that found a plan from where the robot stood.
    pub replans: usize,
    /// Evaluations of every search, those that found nothing included.
    pub evaluations: u64,
    /// Modules executed in physics over all segments.
    pub modules_executed: usize,
    pub segments: Vec<Segment>,
}

impl LoopReport {
    /// What the command prints at the end, the report written to `path`.
    pub fn summary(&self, path: &Path) -> [String; 2] {
        [
            format!(
                "{} segments, the rest of the plan kept {} times, {} open loop, {} re-plans ({} evaluations), {} modules executed in MuJoCo; wrote {}",
                self.segments.len(),
                self.kept,
                self.open_loop,
                self.replans,
                self.evaluations,
                self.modules_executed,
                path.display()
            ),
            if self.verdict == "held" {
                "verdict: held".to_string()
            } else {
                format!(
                    "verdict: not held: {}: {}",
                    self.cause.as_deref().unwrap_or("?"),
                    self.detail.as_deref().unwrap_or("")
                )
            },
        ]
    }
}

/// Why a closed loop could not run (a plan that does not hold is a report, not an error).
#[derive(Debug, thiserror::Error)]
pub enum ClosedLoopError {
    #[error(transparent)]
    Search(#[from] SearchError),
    #[error(transparent)]
    Replay(#[from] ReplayError),
    #[error("{}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot write {}", path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: crate::formats::files::OutputError,
    },
    #[error("{}: {message}", path.display())]
    Json { path: PathBuf, message: String },
    #[error("the replay of {} failed: exit {code:?}", input.display())]
    ReplayFailed { input: PathBuf, code: Option<i32> },
}

/// What a segment's `state.json` says of where the robot stands (beside MuJoCo's state).
#[derive(serde::Deserialize)]
struct Measured {
    body_position: [f64; 3],
    body_rpy: [f64; 3],
    feet: Vec<[f64; 3]>,
}

impl ClosedLoopError {
    /// The exit code a command ends with: a search's own, else 4 (internal).
    pub fn exit(&self) -> selfplan_proto::Exit {
        match self {
            ClosedLoopError::Search(e) => e.exit(),
            _ => selfplan_proto::Exit::Internal,
        }
    }
}

fn write(path: &Path, bytes: &[u8]) -> Result<(), ClosedLoopError> {
    crate::formats::files::write_file(path, bytes).map_err(|source| {
        tracing::error!(path = %path.display(), error = %source, "closed loop: cannot write");
        ClosedLoopError::Write {
            path: path.to_path_buf(),
            source,
        }
    })
}

fn read_json(path: &Path) -> Result<serde_json::Value, ClosedLoopError> {
    let text = std::fs::read_to_string(path).map_err(|source| ClosedLoopError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|e| ClosedLoopError::Json {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// Runs the closed loop; `say` hears a line per segment.
pub fn run_closed_loop(
    c: &ClosedLoop<'_>,
    interrupted: &Arc<AtomicBool>,
    say: &mut dyn FnMut(&str),
) -> Result<LoopReport, ClosedLoopError> {
    say(&format!(
        "closed loop: {} modules in MuJoCo between re-plans, {} s a pose",
        c.every, c.settings.seconds_per_pose
    ));
    let sim = crate::run::prepared::build_sim(&c.scenario)?;
    write(
        &c.out.join("model.xml"),
        mjcf_model(&c.scenario, &sim, &c.servos).as_bytes(),
    )?;
    let tool = c.out.join("replay.py");
    write(&tool, c.tool.as_bytes())?;
    let mut report = LoopReport {
        verdict: "not held".into(),
        cause: None,
        detail: None,
        replan_every: c.every,
        kept: 0,
        open_loop: 0,
        replans: 0,
        evaluations: 0,
        modules_executed: 0,
        segments: Vec::new(),
    };
    let mut plan = c.plan.clone();
    let mut start: Option<StartState> = None;
    // Modules of `plan` executed already (from `start`): more than 0 when the robot went on
    // open loop because where it stood could not be planned from.
    let mut done = 0;
    let mut evaluations = 0;
    loop {
        let index = report.segments.len();
        let mut sc = c.scenario.clone();
        sc.start_state.clone_from(&start);
        let sim = crate::run::prepared::build_sim(&sc)?;
        let (lines, e) = trace_plan(&sim, &plan);
        let executed = e.executed as usize;
        let k = c.every.min(executed.saturating_sub(done));
        let last = done + k == executed;
        let before = lines.iter().rev().find(|l| l.index <= done).cloned();
        let lines: Vec<_> = lines
            .into_iter()
            .filter(|l| l.index > done && l.index <= done + k)
            .collect();
        let name = format!("segment-{index:03}");
        let dir = c.out.join(&name);
        std::fs::create_dir_all(&dir).map_err(|source| ClosedLoopError::Io {
            path: dir.clone(),
            source,
        })?;
        let mut input = replay_input(&sim, &sc.name, &lines, &c.settings, "../model.xml");
        if let Some(b) = before.filter(|_| done > 0) {
            // Going on open loop: the segment starts where the plan's module `done` ended.
            input.start_joints = b
                .joints
                .iter()
                .map(|j| [j.hip_yaw, j.hip_pitch, j.knee])
                .collect();
            input.start_contact = b.feet.iter().map(|f| f.contact).collect();
            input.start_feet = b.feet.iter().map(|f| [f.x, f.y, f.z]).collect();
        }
        input.resume_state = (index > 0).then(|| format!("../segment-{:03}/state.json", index - 1));
        input.save_state = Some("state.json".into());
        input.check_goal = last;
        let input_path = dir.join("replay-input.json");
        let json = serde_json::to_vec(&input).map_err(|e| ClosedLoopError::Json {
            path: input_path.clone(),
            message: e.to_string(),
        })?;
        write(&input_path, &json)?;
        let physics = dir.join("physics.json");
        let code = run_replay(&c.python, &[&tool, &input_path, &physics], interrupted)?;
        if !matches!(code, Some(0 | 1)) {
            return Err(ClosedLoopError::ReplayFailed {
                input: input_path,
                code,
            });
        }
        let verdict = read_json(&physics)?;
        let text = |v: &serde_json::Value| v.as_str().map(str::to_owned);
        let held = verdict["verdict"] == "held";
        let segment = Segment {
            index,
            modules: k,
            plan_modules: plan.len(),
            model_executed: e.executed,
            verdict: text(&verdict["verdict"]).unwrap_or_default(),
            cause: text(&verdict["cause"]),
            detail: text(&verdict["first"]["detail"]),
            physics: physics.clone(),
            start: start.clone(),
            after_modules: done,
            evaluations,
        };
        say(&format!(
            "segment {index}: {k} modules from {}: {}{}",
            match (&start, done) {
                (_, 1..) => "where the plan had left it (open loop)",
                (Some(_), 0) => "where the robot stood",
                (None, 0) => "the start",
            },
            segment.verdict,
            segment
                .detail
                .as_deref()
                .map(|d| format!(" ({}: {d})", segment.cause.as_deref().unwrap_or("")))
                .unwrap_or_default()
        ));
        report.modules_executed += k;
        report.segments.push(segment);
        if !held || last {
            if held && e.reached {
                report.verdict = "held".into();
            } else if held {
                report.cause = Some("goal missed".into());
                report.detail = Some(format!(
                    "the last plan executes {executed} of {} modules in our model and does not reach the goal",
                    plan.len()
                ));
            } else {
                report.cause = text(&verdict["cause"]);
                report.detail = text(&verdict["first"]["detail"]);
            }
            return Ok(report);
        }
        // Where the robot stands now, as MuJoCo has it, and the energy our model says the
        // segment's modules spent.
        let state_path = dir.join("state.json");
        let measured: Measured =
            serde_json::from_value(read_json(&state_path)?).map_err(|e| ClosedLoopError::Json {
                path: state_path.clone(),
                message: e.to_string(),
            })?;
        let mut next = StartState {
            body_position: measured.body_position,
            body_rpy: measured.body_rpy,
            feet: measured.feet,
            energy: 0.0,
        };
        next.energy = sim.evaluate(&plan[..done + k]).energy;
        // MuJoCo's contacts are soft: a loaded sphere sinks about 1.5 mm into the ground. A
        // standing foot is on the terrain; its measured x and y say where.
        for f in &mut next.feet {
            f[2] = sim.terrain().surface_at(f[0], f[1]).unwrap_or(f[2]);
        }
        let mut sc = c.scenario.clone();
        sc.start_state = Some(next.clone());
        // The rest of the plan, traced again from where the robot stands: kept when it still
        // reaches the goal in our model (its joint targets are then those of the measured state),
        // else the search starts from it.
        let rest = plan[done + k..].to_vec();
        let from_here = match crate::run::prepared::build_sim(&sc) {
            Ok(sim) => Some(sim.evaluate(&rest)),
            Err(_) => None,
        };
        if from_here.is_some_and(|e| e.reached) {
            report.kept += 1;
            evaluations = 1;
            plan = rest;
            start = Some(next);
            done = 0;
            continue;
        }
        let p = match crate::run::prepared::prepare_after(sc, Vec::new(), vec![rest]) {
            Ok(p) => p,
            Err(e) => {
                // Where the robot stands is no start our model takes (a body inside its
                // clearance, say): it goes on with the plan it has, open loop, and tries again
                // after the next segment.
                say(&format!(
                    "segment {index}: the measured state cannot be planned from ({}): going on open loop",
                    crate::error_chain(&e)
                ));
                report.open_loop += 1;
                evaluations = 0;
                done += k;
                continue;
            }
        };
        let outcome = crate::search::search(&c.flags, &p, c.seed, interrupted, &mut QuietView)?;
        report.evaluations += outcome.evaluations;
        evaluations = outcome.evaluations;
        match outcome.best {
            Some(best) if best.eval.reached => {
                report.replans += 1;
                plan = best.plan.to_vec();
                start = Some(next);
                done = 0;
            }
            best => {
                // No plan from here reaches the goal within the search's budget: the robot goes
                // on with the plan it has, open loop, as for a start our model refuses.
                say(&format!(
                    "segment {index}: no plan from where the robot stood reaches the goal in {} evaluations (best fitness {:.3}): going on open loop",
                    outcome.evaluations,
                    best.map_or(f64::NAN, |b| b.eval.fitness)
                ));
                report.open_loop += 1;
                done += k;
            }
        }
    }
}
