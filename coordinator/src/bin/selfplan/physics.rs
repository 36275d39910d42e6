//! `selfplan export mjcf` and `selfplan physics`: the scenario as a MuJoCo model, and a plan
//! replayed in MuJoCo by the replay tool (`tools/physics/replay.py`, built into this binary and
//! written beside the model), run by a Python that has `mujoco` (the environment
//! [`replay::python_with`] makes on first use, or `--python`).

use crate::commands::{Failure, bad_input, build_sim, internal, load, write_output};
use selfplan_coordinator::formats::mjcf::{MjcfServos, mjcf_model};
use selfplan_coordinator::formats::physics::{PhysicsSettings, Render, replay_input};
use selfplan_coordinator::formats::planfile::read_replayed_plan;
use selfplan_coordinator::formats::trace::trace_plan;
use selfplan_coordinator::process::replay;
use selfplan_proto::Exit;
use std::path::{Path, PathBuf};

/// The replay tool and the packages it needs, pinned.
const REPLAY_PY: &str = include_str!("../../../../tools/physics/replay.py");
const REQUIREMENTS: &str = include_str!("../../../../tools/physics/requirements.txt");

#[derive(clap::Subcommand, Debug)]
pub enum ExportWhat {
    /// The robot and the scenario's terrain as a MuJoCo model: DIR/model.xml (MJCF).
    Mjcf(MjcfArgs),
}

#[derive(clap::Args, Debug)]
pub struct MjcfArgs {
    scenario: PathBuf,
    /// Directory for model.xml.
    #[arg(long, default_value = "mjcf")]
    out: PathBuf,
    #[command(flatten)]
    servos: MjcfServos,
}

#[derive(clap::Args, Debug)]
pub struct PhysicsArgs {
    scenario: PathBuf,
    plan: PathBuf,
    /// Directory for physics.json, model.xml and the replay's input.
    #[arg(long, default_value = "physics")]
    out: PathBuf,
    #[command(flatten)]
    settings: PhysicsSettings,
    #[command(flatten)]
    servos: MjcfServos,
    /// Also draw the replay: DIR/frames/NNNN.png (a side view following the body), the animated
    /// DIR/replay.gif and DIR/sheet.png (twelve frames), rendered offscreen (EGL).
    #[arg(long)]
    render: bool,
    /// With --render: a frame every N poses; default about 150 frames over the plan.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    render_every: Option<u64>,
    /// Check the model's kinematics instead of replaying: every traced pose put into the model
    /// (body pose and joints), MuJoCo's tips against the trace's feet (exit 0 within 1e-6 m).
    #[arg(long)]
    check_kinematics: bool,
    /// Closed loop: execute K modules in MuJoCo, read where the robot stands (body pose,
    /// footholds), plan the rest from there (in process, as `plan --start-state` does) and go
    /// on; DIR/closed-loop.json and DIR/segment-NNN/ hold each segment's replay.
    #[arg(long, value_name = "K", value_parser = clap::value_parser!(u64).range(1..=100_000),
        conflicts_with_all = ["render", "check_kinematics"])]
    replan_every: Option<u64>,
    /// The re-plans' master seed (with --replan-every).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// A Python that has `mujoco` (default: a virtual environment made on first use under
    /// $SELFPLAN_PHYSICS_VENV, else $XDG_CACHE_HOME/selfplan or ~/.cache/selfplan).
    #[arg(long)]
    python: Option<PathBuf>,
}

pub fn export(what: &ExportWhat) -> Result<Exit, Failure> {
    match what {
        ExportWhat::Mjcf(a) => {
            let sc = load(&a.scenario)?;
            let sim = build_sim(&sc)?;
            let servos = a.servos;
            servos.check().map_err(bad_input)?;
            crate::study::make_dir(&a.out)?;
            let out = a.out.join("model.xml");
            write_output("--out", &out, mjcf_model(&sc, &sim, &servos).as_bytes())?;
            selfplan_coordinator::outln!("wrote {}", out.display());
            Ok(Exit::Success)
        }
    }
}

pub fn physics(a: &PhysicsArgs) -> Result<Exit, Failure> {
    let (settings, servos) = (a.settings, a.servos);
    settings.check().map_err(bad_input)?;
    servos.check().map_err(bad_input)?;
    let sc = load(&a.scenario)?;
    let plan = read_replayed_plan(&a.plan, sc.inventory()).map_err(bad_input)?;
    let sim = build_sim(&sc)?;
    crate::study::make_dir(&a.out)?;
    let python = || match &a.python {
        Some(p) => Ok(p.clone()),
        None => replay::venv_dir()
            .and_then(|v| replay::python_with(&v, REQUIREMENTS))
            .map_err(internal),
    };
    if let Some(k) = a.replan_every {
        return closed_loop(a, sc, plan, k, python()?);
    }
    let (lines, e) = trace_plan(&sim, &plan);
    if !e.reached {
        selfplan_coordinator::errln!(
            "selfplan: note: the plan does not reach the goal in our model ({} of {} modules executed): its executed part is replayed",
            e.executed,
            plan.len()
        );
    }
    let model = a.out.join("model.xml");
    write_output("--out", &model, mjcf_model(&sc, &sim, &servos).as_bytes())?;
    let mut input = replay_input(&sim, &sc.name, &lines, &settings, "model.xml");
    if a.render {
        input.render = Some(Render::of(input.poses.len(), a.render_every));
    }
    let input_path = a.out.join("replay-input.json");
    let json = serde_json::to_vec(&input).map_err(internal)?;
    write_output("--out", &input_path, &json)?;
    let tool = a.out.join("replay.py");
    write_output("--out", &tool, REPLAY_PY.as_bytes())?;
    let python = python()?;
    let report = a.out.join("physics.json");
    let _ = std::fs::remove_file(&report);
    let fk = Path::new("--check-fk");
    let args: Vec<&Path> = if a.check_kinematics {
        vec![&tool, fk, &input_path]
    } else {
        selfplan_coordinator::outln!(
            "replaying {} poses of {} in MuJoCo, {} s each",
            input.poses.len(),
            a.plan.display(),
            settings.seconds_per_pose
        );
        vec![&tool, &input_path, &report]
    };
    match replay::run_replay(&python, &args, &crate::commands::interrupt()).map_err(internal)? {
        Some(0) => Ok(Exit::Success),
        Some(1) => Ok(Exit::NotReached),
        Some(2) => Err(bad_input(anyhow::anyhow!(
            "the replay refused its input {}",
            input_path.display()
        ))),
        code => Err(internal(anyhow::anyhow!(
            "the replay ({}) failed: exit {code:?}",
            python.display()
        ))),
    }
}

/// `physics --replan-every K`: the closed loop, its report written and summed up; exit 0 held.
fn closed_loop(
    a: &PhysicsArgs,
    scenario: selfplan_coordinator::Scenario,
    plan: Vec<selfplan_proto::ModuleId>,
    every: u64,
    python: PathBuf,
) -> Result<Exit, Failure> {
    use selfplan_coordinator::process::closed_loop::{ClosedLoop, run_closed_loop};
    let c = ClosedLoop {
        scenario,
        plan,
        every: usize::try_from(every).map_err(internal)?,
        seed: a.seed,
        flags: selfplan_coordinator::SearchFlags {
            quiet: true,
            in_process: true,
            ..selfplan_coordinator::SearchFlags::default()
        },
        settings: a.settings,
        servos: a.servos,
        python,
        tool: REPLAY_PY,
        out: a.out.clone(),
    };
    let say = &mut |line: &str| selfplan_coordinator::outln!("{line}");
    let report = run_closed_loop(&c, &crate::commands::interrupt(), say)?;
    let out = a.out.join("closed-loop.json");
    let json = serde_json::to_vec_pretty(&report).map_err(internal)?;
    write_output("--out", &out, &json)?;
    for line in report.summary(&out) {
        selfplan_coordinator::outln!("{line}");
    }
    Ok(if report.verdict == "held" {
        Exit::Success
    } else {
        Exit::NotReached
    })
}
