//! What `selfplan physics` hands the MuJoCo replay (`tools/physics/replay.py`): the plan's
//! traced poses (body pose, every limb's joints, which limbs stand, the feet), the start, the goal
//! and the thresholds of the verdict, as one JSON document; and the settings' validation. Pure:
//! builds the document from a simulator and a trace.

use crate::formats::trace::TraceLine;
use nalgebra::{UnitQuaternion, Vector3};
use selfplan_sim::kinematics::solve_limb;
use selfplan_sim::{LimbRole, Simulator};
use serde::Serialize;

/// The longest straight move of the body or a tip between two joint targets of the replay,
/// metres, and the largest turn of the body, radians: the motion between traced poses is the
/// simulator's (the body along a line and turning about one axis, standing feet fixed, raised
/// tips carried with the body, a swinging tip through its path's waypoints), solved by inverse
/// kinematics at these sub-steps.
pub const TARGET_STEP_M: f64 = 0.004;
pub const TARGET_TURN_RAD: f64 = 0.0175;
/// A foot this close to the terrain's height under it rests on the terrain, metres.
const GROUNDED_M: f64 = 1e-9;
/// Sub-steps of one traced motion, at most.
const MAX_TARGETS: usize = 4000;

/// The replay's timing and the thresholds of its verdict (README, `selfplan physics`): the
/// command's flags, their defaults written once, in the clap attributes.
#[derive(clap::Args, Clone, Copy, Debug, PartialEq, Serialize)]
pub struct PhysicsSettings {
    /// Seconds each traced pose is reached in (minimum-jerk joint targets).
    #[arg(long, default_value_t = 2.0)]
    pub seconds_per_pose: f64,
    /// Seconds the start pose is held before the first move.
    #[arg(long, default_value_t = 1.0)]
    pub settle_seconds: f64,
    /// Largest body position error against the plan at any pose, metres.
    #[arg(long = "max-body-error", default_value_t = 0.010)]
    pub max_body_error_m: f64,
    /// Largest body orientation error against the plan at any pose, degrees.
    #[arg(long = "max-tilt-error", default_value_t = 3.0)]
    pub max_tilt_error_deg: f64,
    /// The farthest a standing foot's sole may slide (rolling is not sliding), metres.
    #[arg(long = "max-slip", default_value_t = 0.005)]
    pub max_slip_m: f64,
    /// Seconds an actuator may stay at its force limit.
    #[arg(long, default_value_t = 0.02)]
    pub saturation_seconds: f64,
    /// A fall: the body turned more than this from the plan's orientation, degrees ...
    #[arg(long = "fall-tilt", default_value_t = 30.0)]
    pub fall_tilt_deg: f64,
    /// ... or lower than the plan by more than this, metres.
    #[arg(long = "fall-drop", default_value_t = 0.03)]
    pub fall_drop_m: f64,
}

impl Default for PhysicsSettings {
    /// The command line's defaults: an empty command line parsed.
    fn default() -> Self {
        #[derive(clap::Parser)]
        struct Empty {
            #[command(flatten)]
            settings: PhysicsSettings,
        }
        <Empty as clap::Parser>::parse_from(["selfplan"]).settings
    }
}

/// A setting (of the replay or the exported model's servos) out of its range.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("{flag} {value}: must be within [{lo}, {hi}]")]
pub struct SettingError {
    pub flag: &'static str,
    pub value: f64,
    pub lo: f64,
    pub hi: f64,
}

/// The first of `(flag, value, lo, hi)` whose value is outside `[lo, hi]` (NaN included).
pub fn check_ranges(table: &[(&'static str, f64, f64, f64)]) -> Result<(), SettingError> {
    match table.iter().find(|(_, v, lo, hi)| !(lo..=hi).contains(&v)) {
        Some(&(flag, value, lo, hi)) => Err(SettingError {
            flag,
            value,
            lo,
            hi,
        }),
        None => Ok(()),
    }
}

impl PhysicsSettings {
    /// Every setting within its documented range (the flags' names in the error).
    pub fn check(&self) -> Result<(), SettingError> {
        check_ranges(&[
            ("--seconds-per-pose", self.seconds_per_pose, 0.01, 60.0),
            ("--settle-seconds", self.settle_seconds, 0.0, 60.0),
            ("--max-body-error", self.max_body_error_m, 1e-5, 1.0),
            ("--max-tilt-error", self.max_tilt_error_deg, 0.01, 90.0),
            ("--max-slip", self.max_slip_m, 1e-5, 1.0),
            ("--saturation-seconds", self.saturation_seconds, 0.001, 10.0),
            ("--fall-tilt", self.fall_tilt_deg, 1.0, 90.0),
            ("--fall-drop", self.fall_drop_m, 0.001, 1.0),
        ])
    }
}

/// One traced pose as the replay reads it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ReplayPose {
    pub index: usize,
    pub module: u16,
    pub phase: &'static str,
    /// x, y, z, roll, pitch, yaw.
    pub body: [f64; 6],
    /// Per limb (the robot's order): hip yaw, hip pitch, knee.
    pub joints: Vec<[f64; 3]>,
    /// Per limb: whether it stands at this pose.
    pub contact: Vec<bool>,
    /// Per limb: the trace's contact point (a leg's sphere bottom, a manipulator's tip).
    pub feet: Vec<[f64; 3]>,
    /// Per limb: whether its foot rests on the terrain at this pose (stands, or is put down and
    /// not yet loaded, or is unloaded and not yet raised).
    pub grounded: Vec<bool>,
    /// The joint targets along the motion from the previous pose to this one, evenly spaced in
    /// the motion's parameter, the last this pose's `joints` (per target, per limb: hip yaw, hip
    /// pitch, knee).
    pub targets: Vec<Vec<[f64; 3]>>,
}

/// The tread a leg's foot ends the plan on.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct FinalTread {
    pub limb: u8,
    pub x0: f64,
    pub x1: f64,
    pub z: f64,
}

/// The replay's input document.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ReplayInput {
    /// The MJCF file, relative to this document.
    pub model: String,
    pub scenario: String,
    pub seconds_per_pose: f64,
    pub settle_seconds: f64,
    /// The verdict's thresholds (every setting, under the names the replay reads).
    pub thresholds: PhysicsSettings,
    /// Limb ids in the robot's (and the model's) order.
    pub limbs: Vec<u8>,
    pub legs: Vec<u8>,
    pub foot_radius: f64,
    pub goal_x: f64,
    /// A goal region in the plane (x, y, radius), checked in place of `goal_x`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub goal_disk: Option<[f64; 3]>,
    pub start_joints: Vec<[f64; 3]>,
    pub start_contact: Vec<bool>,
    /// Per limb: the start's contact points.
    pub start_feet: Vec<[f64; 3]>,
    pub poses: Vec<ReplayPose>,
    pub final_treads: Vec<FinalTread>,
    /// `--render`: frames every this many poses, their size in pixels.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub render: Option<Render>,
    /// A closed loop's segment: the state file to go on from (relative to the report's
    /// directory) instead of settling the start pose, and the file to save the state in at the
    /// end (the measured body pose and footholds with MuJoCo's state).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub resume_state: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub save_state: Option<String>,
    /// Whether the goal is checked at the end (a closed loop's segments before the last: no).
    pub check_goal: bool,
}

/// The pictures of a replay (`--render`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Render {
    pub every_poses: usize,
    pub width: u32,
    pub height: u32,
}

impl Render {
    /// 480 x 270 frames of a replay of `poses` poses, every `every` poses or about 150 in all.
    pub fn of(poses: usize, every: Option<u64>) -> Render {
        Render {
            every_poses: every.map_or_else(
                || poses.div_ceil(150).max(1),
                |n| usize::try_from(n).unwrap_or(usize::MAX),
            ),
            width: 480,
            height: 270,
        }
    }
}

/// The replay's input for the plan traced as `lines` on `sim` of scenario `scenario`, the
/// model at `model` (relative to the document).
pub fn replay_input(
    sim: &Simulator,
    scenario: &str,
    lines: &[TraceLine],
    settings: &PhysicsSettings,
    model: &str,
) -> ReplayInput {
    let robot = sim.robot();
    let start = sim.start();
    let mut poses = Vec::with_capacity(lines.len());
    let mut prev: Option<&TraceLine> = None;
    for l in lines {
        let joints: Vec<[f64; 3]> = l
            .joints
            .iter()
            .map(|j| [j.hip_yaw, j.hip_pitch, j.knee])
            .collect();
        let targets = match prev {
            Some(a) => targets_between(sim, a, l),
            None => vec![joints.clone()],
        };
        poses.push(ReplayPose {
            index: l.index,
            module: l.module,
            phase: l.phase,
            body: [
                l.body.x,
                l.body.y,
                l.body.z,
                l.body.roll,
                l.body.pitch,
                l.body.yaw,
            ],
            joints,
            contact: l.feet.iter().map(|f| f.contact).collect(),
            feet: l.feet.iter().map(|f| [f.x, f.y, f.z]).collect(),
            grounded: l
                .feet
                .iter()
                .zip(&sim.robot().limbs)
                .map(|(f, m)| {
                    m.role == LimbRole::Leg
                        && (f.contact
                            || sim
                                .terrain()
                                .surface_at(f.x, f.y)
                                .is_some_and(|h| (f.z - h).abs() < GROUNDED_M))
                })
                .collect(),
            targets,
        });
        prev = Some(l);
    }
    let final_treads = lines
        .last()
        .map(|l| {
            l.feet
                .iter()
                .zip(&robot.limbs)
                .filter(|(_, m)| m.role == LimbRole::Leg)
                .map(|(f, m)| {
                    // On boxes or a map: the foot at its traced height, wherever in x.
                    let around = selfplan_sim::Tread {
                        x0: f.x - 1.0,
                        x1: f.x + 1.0,
                        z: f.z,
                    };
                    let t = match sim.terrain().profile() {
                        Some(p) if !sim.terrain().has_solids() => p.tread_at(f.x),
                        _ => around,
                    };
                    FinalTread {
                        limb: m.id,
                        x0: t.x0,
                        x1: t.x1,
                        z: t.z,
                    }
                })
                .collect()
        })
        .unwrap_or_default();
    ReplayInput {
        model: model.to_string(),
        scenario: scenario.to_string(),
        seconds_per_pose: settings.seconds_per_pose,
        settle_seconds: settings.settle_seconds,
        thresholds: *settings,
        limbs: robot.limbs.iter().map(|m| m.id).collect(),
        legs: robot
            .limbs
            .iter()
            .filter(|m| m.role == LimbRole::Leg)
            .map(|m| m.id)
            .collect(),
        foot_radius: robot.limb_model.radius,
        goal_x: sim.config().goal_x,
        goal_disk: sim.config().goal_disk.map(|g| [g.x, g.y, g.radius]),
        start_joints: start.limbs.iter().map(|l| l.pose.q).collect(),
        start_contact: start.limbs.iter().map(|l| l.contact).collect(),
        start_feet: start
            .limbs
            .iter()
            .zip(&robot.limbs)
            .map(|(l, m)| {
                let drop = if m.role == LimbRole::Leg {
                    robot.limb_model.radius
                } else {
                    0.0
                };
                [l.tip.x, l.tip.y, l.tip.z - drop]
            })
            .collect(),
        poses,
        final_treads,
        render: None,
        resume_state: None,
        save_state: None,
        check_goal: true,
    }
}

type V3 = Vector3<f64>;

fn body_of(l: &TraceLine) -> (V3, UnitQuaternion<f64>) {
    let b = &l.body;
    (
        V3::new(b.x, b.y, b.z),
        UnitQuaternion::from_euler_angles(b.roll, b.pitch, b.yaw),
    )
}

/// The joint targets of the motion from traced pose `a` to traced pose `b` (see
/// [`TARGET_STEP_M`]); the last is `b`'s joints exactly. A sub-step the inverse kinematics
/// cannot solve (never, for a motion the simulator checked) takes the joints interpolated.
pub fn targets_between(sim: &Simulator, a: &TraceLine, b: &TraceLine) -> Vec<Vec<[f64; 3]>> {
    let robot = sim.robot();
    let r = robot.limb_model.radius;
    let (pa, qa) = body_of(a);
    let (pb, qb) = body_of(b);
    let centre = |f: &crate::formats::trace::FootPoint, m: &selfplan_sim::LimbMount| {
        let drop = if m.role == LimbRole::Leg { r } else { 0.0 };
        V3::new(f.x, f.y, f.z + drop)
    };
    enum Tip {
        /// Fixed in the world (a standing foot) or moving straight in the world.
        World(V3, V3),
        /// Carried with the body: body-frame positions at both ends.
        Body(V3, V3),
        /// Through waypoints (world), by arc length.
        Path(Vec<V3>, f64),
    }
    let mut longest = (pb - pa).norm();
    let tips: Vec<Tip> = robot
        .limbs
        .iter()
        .enumerate()
        .map(|(k, m)| {
            let ta = centre(&a.feet[k], m);
            let tb = centre(&b.feet[k], m);
            if let Some(p) = b.path.as_ref().filter(|p| p.limb == m.id) {
                let drop = if m.role == LimbRole::Leg { r } else { 0.0 };
                let mut pts = vec![ta];
                pts.extend(p.waypoints.iter().map(|w| V3::new(w[0], w[1], w[2] + drop)));
                let len: f64 = pts.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
                longest = longest.max(len);
                Tip::Path(pts, len)
            } else if a.feet[k].contact {
                longest = longest.max((tb - ta).norm());
                Tip::World(ta, tb)
            } else {
                let la = qa.inverse() * (ta - pa);
                let lb = qb.inverse() * (tb - pb);
                longest = longest.max((lb - la).norm());
                Tip::Body(la, lb)
            }
        })
        .collect();
    let turn = qa.angle_to(&qb);
    let n = ((longest / TARGET_STEP_M).ceil() as usize)
        .max((turn / TARGET_TURN_RAD).ceil() as usize)
        .clamp(1, MAX_TARGETS);
    let ja: Vec<[f64; 3]> = a
        .joints
        .iter()
        .map(|j| [j.hip_yaw, j.hip_pitch, j.knee])
        .collect();
    let jb: Vec<[f64; 3]> = b
        .joints
        .iter()
        .map(|j| [j.hip_yaw, j.hip_pitch, j.knee])
        .collect();
    let mut out = Vec::with_capacity(n);
    for step in 1..n {
        let u = step as f64 / n as f64;
        let pos = pa + (pb - pa) * u;
        let rot = qa.slerp(&qb, u);
        let targets = robot
            .limbs
            .iter()
            .zip(&tips)
            .enumerate()
            .map(|(k, (m, tip))| {
                let at = match tip {
                    Tip::World(ta, tb) => ta + (tb - ta) * u,
                    Tip::Body(la, lb) => pos + rot * (la + (lb - la) * u),
                    Tip::Path(pts, len) => along(pts, len * u),
                };
                match solve_limb(&robot.limb_model, m, &pos, &rot.to_rotation_matrix(), &at) {
                    Ok(p) => p.q,
                    Err(_) => std::array::from_fn(|i| ja[k][i] + (jb[k][i] - ja[k][i]) * u),
                }
            })
            .collect();
        out.push(targets);
    }
    out.push(jb);
    out
}

/// The point at arc length `s` along the polyline `pts`.
fn along(pts: &[V3], s: f64) -> V3 {
    let mut left = s;
    for w in pts.windows(2) {
        let d = (w[1] - w[0]).norm();
        if left <= d && d > 0.0 {
            return w[0] + (w[1] - w[0]) * (left / d);
        }
        left -= d;
    }
    *pts.last().expect("a path has points")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_are_within_range_and_a_bad_setting_is_named() {
        assert_eq!(PhysicsSettings::default().check(), Ok(()));
        let bad = PhysicsSettings {
            max_slip_m: -1.0,
            ..PhysicsSettings::default()
        };
        let e = bad.check().expect_err("refused");
        assert_eq!(e.flag, "--max-slip");
        assert_eq!(e.to_string(), "--max-slip -1: must be within [0.00001, 1]");
        let nan = PhysicsSettings {
            seconds_per_pose: f64::NAN,
            ..PhysicsSettings::default()
        };
        assert_eq!(nan.check().expect_err("NaN").flag, "--seconds-per-pose");
    }
}
