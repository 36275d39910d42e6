//! `selfplan export mjcf` and `selfplan physics`: the scenario as a MuJoCo model, and a plan
//! replayed in MuJoCo by the replay tool (`tools/physics/replay.py`, built into this binary and
//! written beside the model), run by a Python that has `mujoco` (the environment
//! [`replay::python_with`] makes on first use, or `--python`).

use crate::commands::{Failure, bad_input, build_sim, internal, load, write_output};
use selfplan_coordinator::formats::mjcf::{MjcfServos, mjcf_model};
use selfplan_coordinator::formats::physics::{PhysicsSettings, Render, replay_input};
use selfplan_coordinator::formats::trace::trace_plan;
use selfplan_coordinator::process::replay;
use selfplan_coordinator::read_plan_ids;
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
    servos: ServoArgs,
}

/// The model's position servos.
#[derive(clap::Args, Debug)]
pub struct ServoArgs {
    /// Servo stiffness, newton metres per radian.
    #[arg(long, default_value_t = MjcfServos::default().kp)]
    kp: f64,
    /// Servo damping, newton metre seconds per radian.
    #[arg(long, default_value_t = MjcfServos::default().kv)]
    kv: f64,
}

impl ServoArgs {
    fn servos(&self) -> Result<MjcfServos, Failure> {
        let s = MjcfServos {
            kp: self.kp,
            kv: self.kv,
            ..MjcfServos::default()
        };
        s.check().map_err(bad_input)?;
        Ok(s)
    }
}

#[derive(clap::Args, Debug)]
pub struct PhysicsArgs {
    scenario: PathBuf,
    plan: PathBuf,
    /// Directory for physics.json, model.xml and the replay's input.
    #[arg(long, default_value = "physics")]
    out: PathBuf,
    /// Seconds each traced pose is reached in (minimum-jerk joint targets).
    #[arg(long, default_value_t = PhysicsSettings::default().seconds_per_pose)]
    seconds_per_pose: f64,
    /// Seconds the start pose is held before the first move.
    #[arg(long, default_value_t = PhysicsSettings::default().settle_seconds)]
    settle_seconds: f64,
    /// Largest body position error against the plan, metres.
    #[arg(long, default_value_t = PhysicsSettings::default().max_body_error_m)]
    max_body_error: f64,
    /// Largest body orientation error against the plan, degrees.
    #[arg(long, default_value_t = PhysicsSettings::default().max_tilt_error_deg)]
    max_tilt_error: f64,
    /// The farthest a standing foot's sole may slide (rolling is not sliding), metres.
    #[arg(long, default_value_t = PhysicsSettings::default().max_slip_m)]
    max_slip: f64,
    /// Seconds an actuator may stay at its force limit.
    #[arg(long, default_value_t = PhysicsSettings::default().saturation_seconds)]
    saturation_seconds: f64,
    /// A fall: the body turned more than this from the plan's orientation, degrees.
    #[arg(long, default_value_t = PhysicsSettings::default().fall_tilt_deg)]
    fall_tilt: f64,
    /// A fall: the body lower than the plan by more than this, metres.
    #[arg(long, default_value_t = PhysicsSettings::default().fall_drop_m)]
    fall_drop: f64,
    #[command(flatten)]
    servos: ServoArgs,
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
    #[arg(long, value_name = "K", value_parser = clap::value_parser!(u64).range(1..=100_000))]
    replan_every: Option<u64>,
    /// The re-plans' master seed (with --replan-every).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// A Python that has `mujoco` (default: a virtual environment made on first use under
    /// $SELFPLAN_PHYSICS_VENV, else $XDG_CACHE_HOME/selfplan or ~/.cache/selfplan).
    #[arg(long)]
    python: Option<PathBuf>,
}

impl PhysicsArgs {
    fn settings(&self) -> PhysicsSettings {
        PhysicsSettings {
            seconds_per_pose: self.seconds_per_pose,
            settle_seconds: self.settle_seconds,
            max_body_error_m: self.max_body_error,
            max_tilt_error_deg: self.max_tilt_error,
            max_slip_m: self.max_slip,
            saturation_seconds: self.saturation_seconds,
            fall_tilt_deg: self.fall_tilt,
            fall_drop_m: self.fall_drop,
        }
    }
}

pub fn export(what: &ExportWhat) -> Result<Exit, Failure> {
    match what {
        ExportWhat::Mjcf(a) => {
            let sc = load(&a.scenario)?;
            let sim = build_sim(&sc)?;
            let servos = a.servos.servos()?;
            crate::study::make_dir(&a.out)?;
            let out = a.out.join("model.xml");
            write_output("--out", &out, mjcf_model(&sc, &sim, &servos).as_bytes())?;
            selfplan_coordinator::outln!("wrote {}", out.display());
            Ok(Exit::Success)
        }
    }
}

pub fn physics(a: &PhysicsArgs) -> Result<Exit, Failure> {
    let settings = a.settings();
    settings.check().map_err(bad_input)?;
    let servos = a.servos.servos()?;
    let sc = load(&a.scenario)?;
    let plan = read_plan_ids(&a.plan, sc.inventory()).map_err(bad_input)?;
    let sim = build_sim(&sc)?;
    crate::study::make_dir(&a.out)?;
    let python = || match &a.python {
        Some(p) => Ok(p.clone()),
        None => replay::venv_dir()
            .and_then(|v| replay::python_with(&v, REQUIREMENTS))
            .map_err(internal),
    };
    if let Some(k) = a.replan_every {
        if a.render || a.check_kinematics {
            return Err(bad_input(anyhow::anyhow!(
                "--replan-every replays in segments: without --render or --check-kinematics"
            )));
        }
        return closed_loop(a, sc, plan, k, settings, servos, python()?);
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
        input.render = Some(Render {
            every_poses: a
                .render_every
                .map_or_else(|| input.poses.len().div_ceil(150).max(1), |n| n as usize),
            width: 480,
            height: 270,
        });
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
    sc: selfplan_coordinator::Scenario,
    plan: Vec<selfplan_proto::ModuleId>,
    every: u64,
    settings: PhysicsSettings,
    servos: MjcfServos,
    python: PathBuf,
) -> Result<Exit, Failure> {
    use selfplan_coordinator::process::closed_loop::{ClosedLoop, run_closed_loop};
    let c = ClosedLoop {
        scenario: sc,
        plan,
        every: usize::try_from(every).map_err(internal)?,
        seed: a.seed,
        flags: selfplan_coordinator::SearchFlags {
            quiet: true,
            in_process: true,
            ..selfplan_coordinator::SearchFlags::default()
        },
        settings,
        servos,
        python,
        tool: REPLAY_PY,
        out: a.out.clone(),
    };
    selfplan_coordinator::outln!(
        "closed loop: {} modules in MuJoCo between re-plans, {} s a pose",
        every,
        settings.seconds_per_pose
    );
    let report = run_closed_loop(&c, &crate::commands::interrupt(), &mut |line| {
        selfplan_coordinator::outln!("{line}");
    })
    .map_err(|e| match e {
        selfplan_coordinator::process::closed_loop::ClosedLoopError::Search(e) => Failure::from(e),
        e => internal(e),
    })?;
    let out = a.out.join("closed-loop.json");
    let json = serde_json::to_vec_pretty(&report).map_err(internal)?;
    write_output("--out", &out, &json)?;
    selfplan_coordinator::outln!(
        "{} segments, {} re-plans ({} evaluations), {} modules executed in MuJoCo; wrote {}",
        report.segments.len(),
        report.replans,
        report.evaluations,
        report.modules_executed,
        out.display()
    );
    if report.verdict == "held" {
        selfplan_coordinator::outln!("verdict: held");
        Ok(Exit::Success)
    } else {
        selfplan_coordinator::outln!(
            "verdict: not held: {}: {}",
            report.cause.as_deref().unwrap_or("?"),
            report.detail.as_deref().unwrap_or("")
        );
        Ok(Exit::NotReached)
    }
}
