//! The quasi-static simulator: executes a plan module by module and stops at the first violated
//! constraint. Evaluation is a pure function of (robot, terrain, settings, plan).
//!
//! Module semantics (each a fixed increment from [`Increments`]):
//! - body translation (001-006): along the world axes turned by the body's yaw; supporting feet
//!   stay put, raised limbs move with the body.
//! - body rotation (011-016): about the body's own axes through its centre.
//! - limb N +-x, +-y (N01-N04): a standing foot steps: it lifts to `swing_clearance` above the
//!   highest terrain under its path, moves one increment and is lowered to the terrain (the rest
//!   of the robot must hold it up meanwhile). A raised foot or a manipulator's tip moves at its
//!   height and must clear the terrain on the way.
//! - limb N +z (N05): lifts a standing foot off (the others must then support the robot) or
//!   raises a raised tip. Limb N -z (N06): lowers a raised tip by one increment or until it
//!   touches the terrain, where a leg's foot stands. On a standing foot it is inapplicable.
//! - limb N to initial position (N10): the tip goes to its home under the hip (a leg's foot is
//!   stepped there and placed on the terrain). Already there, it is inapplicable.
//! - drive and turn (051-056) move the whole robot on wheels; grasp/release toggle holding an
//!   object; video on/off, laser scan, recharge, communicate and sleep only spend (or regain)
//!   energy. Each is inapplicable when the robot lacks what it needs or the state forbids it
//!   (grasping while holding, ending a video never started).
//!
//! After each module the checks run in this order, stopping at the first violation:
//! kinematic limits (the geometry of the rest depends on them), terrain interference, limb
//! interference, static stability, actuator saturation, power.

use crate::config::SimConfig;
use crate::kinematics::{LimbPose, V3, solve_limb};
use crate::robot::{JOINT_NAMES, LimbRole, RobotModel};
use crate::terrain::{Step, Terrain};
use nalgebra::{Matrix3, UnitQuaternion};
use parry3d::math::{Pose, Rot3, Vector};
use parry3d::query::intersection_test;
use parry3d::shape::{Capsule, Cuboid};
use selfplan_proto::{Axis, Constraint, Evaluation, Inventory, ModuleId, ModuleKind, Sign, Stop};

/// The state of the robot between modules.
#[derive(Clone, Debug, PartialEq)]
pub struct State {
    pub body_pos: V3,
    pub body_rot: UnitQuaternion<f64>,
    /// Tip positions (world) and poses, in the robot's limb order.
    pub limbs: Vec<LimbState>,
    pub holding: bool,
    pub video_on: bool,
    /// Energy spent so far, joules.
    pub energy: f64,
}

/// One limb's tip and whether it stands on the terrain.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LimbState {
    pub tip: V3,
    pub contact: bool,
    /// Where the foot last stood (a leg's progress counts only where it stands).
    pub foothold: V3,
    pub pose: LimbPose,
}

/// A violated constraint while applying a module.
#[derive(Clone, Debug, PartialEq)]
pub struct Violation {
    pub constraint: Constraint,
    pub detail: String,
}

fn violation(constraint: Constraint, detail: impl Into<String>) -> Violation {
    Violation {
        constraint,
        detail: detail.into(),
    }
}

/// The result of a run: the evaluation and the final state.
#[derive(Clone, Debug)]
pub struct Outcome {
    pub evaluation: Evaluation,
    pub state: State,
}

/// Why a simulator could not be built.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("the start pose violates {constraint}: {detail}")]
    BadStart {
        constraint: Constraint,
        detail: String,
    },
    #[error("robot has no legs")]
    NoLegs,
    #[error(transparent)]
    Macro(selfplan_proto::MacroError),
}

/// Ids up to this value are looked up in a dense table.
const DENSE_IDS: usize = 1024;
/// Length of the thigh near the hip that is not tested against the body, in capsule radii.
const HIP_CLEARANCE_RADII: f64 = 2.5;
/// Length of a standing shank near the foot that is not tested against the terrain, in radii.
const FOOT_CLEARANCE_RADII: f64 = 3.0;

/// A ready simulator for one robot, terrain and settings.
#[derive(Debug)]
pub struct Simulator {
    robot: RobotModel,
    cfg: SimConfig,
    terrain: Terrain,
    kinds: Vec<Option<ModuleKind>>,
    /// Macro modules: id -> the primitive modules it stands for.
    macros: std::collections::BTreeMap<ModuleId, Vec<ModuleId>>,
    start: State,
    /// Body and feet targets for the distance: the start posture moved to the goal.
    body_target: V3,
    tip_targets: Vec<Option<V3>>,
    d0: f64,
    body_shape: Cuboid,
}

impl Simulator {
    /// Builds a simulator. `inventory` gives each module id its meaning; the coordinator has
    /// already validated robot, terrain and settings.
    pub fn new(
        robot: RobotModel,
        cfg: SimConfig,
        steps: &[Step],
        inventory: &Inventory,
    ) -> Result<Simulator, SimError> {
        if !robot.limbs.iter().any(|l| l.role == LimbRole::Leg) {
            return Err(SimError::NoLegs);
        }
        let terrain = Terrain::new(steps, cfg.contact_tolerance);
        let mut kinds = vec![None; DENSE_IDS];
        for m in inventory.iter() {
            if let Some(slot) = kinds.get_mut(usize::from(m.id.get())) {
                *slot = Some(m.kind);
            }
        }
        let macros = inventory
            .macros()
            .map(|m| (m.id, m.modules.clone()))
            .collect();
        let b = &robot.body;
        let body_shape = Cuboid::new(Vector::new(
            (b.length / 2.0) as f32,
            (b.width / 2.0) as f32,
            (b.height / 2.0) as f32,
        ));
        let mut sim = Simulator {
            macros,
            start: State {
                body_pos: V3::zeros(),
                body_rot: UnitQuaternion::identity(),
                limbs: Vec::new(),
                holding: false,
                video_on: false,
                energy: 0.0,
            },
            robot,
            cfg,
            terrain,
            kinds,
            body_target: V3::zeros(),
            tip_targets: Vec::new(),
            d0: 0.0,
            body_shape,
        };
        let start = sim.start_state()?;
        let dx = sim.cfg.goal_x - start.body_pos.x;
        sim.body_target = V3::new(
            sim.cfg.goal_x,
            start.body_pos.y,
            sim.terrain.height_at(sim.cfg.goal_x) + sim.cfg.start.height,
        );
        sim.tip_targets = sim
            .robot
            .limbs
            .iter()
            .zip(&start.limbs)
            .map(|(m, l)| {
                (m.role == LimbRole::Leg).then(|| {
                    let x = l.tip.x + dx;
                    V3::new(x, l.tip.y, sim.terrain.height_at(x))
                })
            })
            .collect();
        sim.d0 = sim.distance(&start);
        sim.start = start;
        Ok(sim)
    }

    fn start_state(&self) -> Result<State, SimError> {
        let s = &self.cfg.start;
        let body_pos = V3::new(s.x, 0.0, self.terrain.height_at(s.x) + s.height);
        let body_rot = UnitQuaternion::from_axis_angle(&V3::y_axis(), s.pitch);
        let limbs = self
            .robot
            .limbs
            .iter()
            .map(|m| {
                let hip_home = V3::from(m.mount) + V3::from(m.home);
                let mut tip = body_pos + body_rot * hip_home;
                let contact = m.role == LimbRole::Leg;
                if contact {
                    tip.z = self.terrain.height_at(tip.x);
                }
                LimbState {
                    tip,
                    contact,
                    foothold: tip,
                    pose: placeholder_pose(tip),
                }
            })
            .collect();
        let mut state = State {
            body_pos,
            body_rot,
            limbs,
            holding: false,
            video_on: false,
            energy: 0.0,
        };
        self.check(&mut state, None)
            .map_err(|v| SimError::BadStart {
                constraint: v.constraint,
                detail: v.detail,
            })?;
        state.energy = 0.0;
        Ok(state)
    }

    /// The robot, terrain and settings.
    pub fn robot(&self) -> &RobotModel {
        &self.robot
    }

    /// The settings.
    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }

    /// The terrain.
    pub fn terrain(&self) -> &Terrain {
        &self.terrain
    }

    /// The state before the first module.
    pub fn start(&self) -> &State {
        &self.start
    }

    /// Evaluates a plan: fitness, executed prefix, energy, distance and why it stopped.
    pub fn evaluate(&self, plan: &[ModuleId]) -> Evaluation {
        self.run(plan, |_, _| {}).evaluation
    }

    /// Runs a plan, calling `observe(i, state)` after each executed module `i` (0-based).
    pub fn run(&self, plan: &[ModuleId], mut observe: impl FnMut(usize, &State)) -> Outcome {
        let mut state = self.start.clone();
        let mut executed = 0u32;
        let mut stop = None;
        let mut reached = self.reached(&state);
        if !reached {
            'genes: for (i, &id) in plan.iter().enumerate() {
                // A macro runs as its constituents in order; it stops at the first that violates
                // a constraint, keeping the state (and so the credit) of those before it.
                let one = [id];
                let (parts, is_macro) = match self.macros.get(&id) {
                    Some(m) => (m.as_slice(), true),
                    None => (&one[..], false),
                };
                for (k, &part) in parts.iter().enumerate() {
                    match self.apply(&state, part) {
                        Ok(next) => {
                            state = next;
                            observe(i, &state);
                            if self.reached(&state) {
                                executed += 1;
                                reached = true;
                                break 'genes;
                            }
                        }
                        Err(v) => {
                            let detail = if is_macro {
                                format!(
                                    "constituent {} ({part}) of macro {id}: {}",
                                    k + 1,
                                    v.detail
                                )
                            } else {
                                v.detail
                            };
                            stop = Some(Stop {
                                constraint: v.constraint,
                                module_index: u32::try_from(i).unwrap_or(u32::MAX),
                                module: id,
                                detail,
                            });
                            break 'genes;
                        }
                    }
                }
                executed += 1;
            }
        }
        let distance = self.distance(&state);
        let w = &self.cfg.fitness;
        let fitness = w.distance * (self.d0 - distance) - w.power * state.energy
            + if reached { w.goal } else { 0.0 };
        Outcome {
            evaluation: Evaluation {
                fitness,
                executed,
                reached,
                energy: state.energy,
                distance,
                stop,
            },
            state,
        }
    }

    /// Whether the goal holds: the body's centre at x >= goal_x with every leg standing (the
    /// checks have established stability).
    pub fn reached(&self, state: &State) -> bool {
        state.body_pos.x >= self.cfg.goal_x
            && self
                .robot
                .limbs
                .iter()
                .zip(&state.limbs)
                .all(|(m, l)| m.role != LimbRole::Leg || l.contact)
    }

    /// The robot's distance to the goal: a blend (`feet_share`) of the body centre's distance to
    /// its target and the feet's distances to theirs (the mean, blended by `laggard_share` with
    /// the farthest foot's), in the x-z plane. A raised foot counts where it last stood: only
    /// standing feet make progress.
    pub fn distance(&self, state: &State) -> f64 {
        let xz = |a: &V3, b: &V3| ((a.x - b.x).powi(2) + (a.z - b.z).powi(2)).sqrt();
        let body = xz(&state.body_pos, &self.body_target);
        let (sum, max, n) = self
            .tip_targets
            .iter()
            .zip(&state.limbs)
            .filter_map(|(t, l)| t.map(|t| xz(&l.foothold, &t)))
            .fold((0.0, 0.0f64, 0usize), |(s, m, n), d| {
                (s + d, m.max(d), n + 1)
            });
        let w = &self.cfg.fitness;
        let feet = if n > 0 {
            (1.0 - w.laggard_share) * sum / n as f64 + w.laggard_share * max
        } else {
            body
        };
        (1.0 - w.feet_share) * body + w.feet_share * feet
    }

    fn kind_of(&self, id: ModuleId) -> Option<ModuleKind> {
        self.kinds.get(usize::from(id.get())).copied().flatten()
    }

    /// Applies one module to `state`, returning the checked next state.
    pub fn apply(&self, state: &State, id: ModuleId) -> Result<State, Violation> {
        let kind = self.kind_of(id).ok_or_else(|| {
            violation(
                Constraint::Inapplicable,
                format!("module {id} is not in the inventory"),
            )
        })?;
        let inc = &self.cfg.increments;
        let en = &self.cfg.energy;
        let mut next = state.clone();
        let mut extra = en.per_module;
        match kind {
            ModuleKind::BodyTranslate { axis, sign } => {
                let mut d = V3::zeros();
                d[axis.index()] = sign.factor() * inc.body_translation;
                let yaw = yaw_of(&state.body_rot);
                let delta = UnitQuaternion::from_axis_angle(&V3::z_axis(), yaw) * d;
                self.move_body(&mut next, delta, UnitQuaternion::identity());
            }
            ModuleKind::BodyRotate { axis, sign } => {
                let ax = match axis {
                    Axis::X => V3::x_axis(),
                    Axis::Y => V3::y_axis(),
                    Axis::Z => V3::z_axis(),
                };
                let r = UnitQuaternion::from_axis_angle(&ax, sign.factor() * inc.body_rotation);
                self.move_body(&mut next, V3::zeros(), r);
            }
            ModuleKind::LimbTranslate { limb, axis, sign } => {
                let i = self.limb(limb)?;
                let mut d = V3::zeros();
                d[axis.index()] = sign.factor() * inc.limb_translation;
                let yaw = yaw_of(&state.body_rot);
                let delta = UnitQuaternion::from_axis_angle(&V3::z_axis(), yaw) * d;
                let leg = self.robot.limbs[i].role == LimbRole::Leg;
                let tip = state.limbs[i].tip;
                match (axis, sign, state.limbs[i].contact) {
                    (Axis::Z, Sign::Neg, true) => {
                        return Err(violation(
                            Constraint::Inapplicable,
                            format!("limb {limb} -z: the foot already stands on the terrain"),
                        ));
                    }
                    (Axis::Z, _, true) => {
                        next.limbs[i].tip = tip + delta;
                        next.limbs[i].contact = false;
                        extra += self.lift_work(delta.z);
                    }
                    (Axis::Z, Sign::Neg, false) => {
                        let ground = self.terrain.height_at(tip.x);
                        let z = (tip.z + delta.z).max(ground);
                        next.limbs[i].tip.z = z;
                        next.limbs[i].contact = leg && z <= ground;
                        if next.limbs[i].contact {
                            next.limbs[i].foothold = next.limbs[i].tip;
                        }
                    }
                    (Axis::Z, Sign::Pos, false) => {
                        next.limbs[i].tip = tip + delta;
                        extra += self.lift_work(delta.z);
                    }
                    (_, _, true) => {
                        extra += self.step_foot(state, &mut next, i, tip + delta)?;
                    }
                    (_, _, false) => {
                        let to = tip + delta;
                        self.clear_path(limb, &tip, &to)?;
                        next.limbs[i].tip = to;
                    }
                }
            }
            ModuleKind::LimbHome { limb } => {
                let i = self.limb(limb)?;
                let m = &self.robot.limbs[i];
                let mut home =
                    state.body_pos + state.body_rot * (V3::from(m.mount) + V3::from(m.home));
                let tip = state.limbs[i].tip;
                if m.role == LimbRole::Leg {
                    home.z = self.terrain.height_at(home.x);
                    let planar = ((home.x - tip.x).powi(2) + (home.y - tip.y).powi(2)).sqrt();
                    if planar < 1e-3 && state.limbs[i].contact {
                        return Err(violation(
                            Constraint::Inapplicable,
                            format!("limb {limb} is already at its initial position"),
                        ));
                    }
                    extra += self.step_foot(state, &mut next, i, home)?;
                } else {
                    if (home - tip).norm() < 1e-3 {
                        return Err(violation(
                            Constraint::Inapplicable,
                            format!("limb {limb} is already at its initial position"),
                        ));
                    }
                    self.clear_path(limb, &tip, &home)?;
                    next.limbs[i].tip = home;
                }
            }
            ModuleKind::Drive { sign } => {
                self.need(self.robot.equipment.wheels, "wheels")?;
                let yaw = yaw_of(&state.body_rot);
                let delta = UnitQuaternion::from_axis_angle(&V3::z_axis(), yaw)
                    * V3::new(sign.factor() * inc.drive, 0.0, 0.0);
                self.move_whole(&mut next, delta, UnitQuaternion::identity());
            }
            ModuleKind::Turn { sign } => {
                self.need(self.robot.equipment.wheels, "wheels")?;
                let r = UnitQuaternion::from_axis_angle(&V3::z_axis(), sign.factor() * inc.turn);
                self.move_whole(&mut next, V3::zeros(), r);
            }
            ModuleKind::Grasp | ModuleKind::Release => {
                self.need(self.robot.equipment.gripper, "a gripper")?;
                let grasp = kind == ModuleKind::Grasp;
                if grasp == state.holding {
                    let what = if grasp {
                        "already holds an object"
                    } else {
                        "holds nothing"
                    };
                    return Err(violation(
                        Constraint::Inapplicable,
                        format!("the gripper {what}"),
                    ));
                }
                next.holding = grasp;
            }
            ModuleKind::TransmitVideo | ModuleKind::EndVideo => {
                self.need(
                    self.robot.equipment.camera && self.robot.equipment.radio,
                    "a camera and a radio",
                )?;
                let start = kind == ModuleKind::TransmitVideo;
                if start == state.video_on {
                    let what = if start {
                        "already transmitting"
                    } else {
                        "not transmitting"
                    };
                    return Err(violation(
                        Constraint::Inapplicable,
                        format!("video is {what}"),
                    ));
                }
                next.video_on = start;
                extra += en.video;
            }
            ModuleKind::LaserScan => {
                self.need(self.robot.equipment.laser, "a laser")?;
                extra += en.laser_scan;
            }
            ModuleKind::Recharge => {
                self.need(self.robot.equipment.solar_arrays, "solar arrays")?;
                extra -= en.recharge.min(state.energy + extra);
            }
            ModuleKind::Communicate => {
                self.need(self.robot.equipment.radio, "a radio")?;
                extra += en.communicate;
            }
            ModuleKind::Sleep => extra += en.sleep,
        }
        next.energy += extra;
        self.check(&mut next, Some(state))?;
        Ok(next)
    }

    fn need(&self, has: bool, what: &str) -> Result<(), Violation> {
        if has {
            Ok(())
        } else {
            Err(violation(
                Constraint::Inapplicable,
                format!("the robot has no {what}"),
            ))
        }
    }

    fn limb(&self, limb: u8) -> Result<usize, Violation> {
        self.robot.limb_index(limb).ok_or_else(|| {
            violation(
                Constraint::Inapplicable,
                format!("the robot has no limb {limb}"),
            )
        })
    }

    fn lift_work(&self, dz: f64) -> f64 {
        self.robot.limb_model.mass() * self.cfg.gravity * dz.max(0.0)
    }

    /// Moves the body; standing feet stay, other tips keep their place relative to the body.
    fn move_body(&self, next: &mut State, delta: V3, rot: UnitQuaternion<f64>) {
        let old_pos = next.body_pos;
        let old_rot = next.body_rot;
        next.body_pos = old_pos + delta;
        next.body_rot = old_rot * rot;
        for l in next.limbs.iter_mut().filter(|l| !l.contact) {
            let local = old_rot.inverse() * (l.tip - old_pos);
            l.tip = next.body_pos + next.body_rot * local;
        }
    }

    /// Moves the whole robot (wheels): every tip moves with the body, feet follow the terrain.
    fn move_whole(&self, next: &mut State, delta: V3, rot: UnitQuaternion<f64>) {
        let old_pos = next.body_pos;
        let old_rot = next.body_rot;
        next.body_pos = old_pos + delta;
        next.body_rot = rot * old_rot;
        for l in next.limbs.iter_mut() {
            let rel = l.tip - old_pos;
            l.tip = next.body_pos + rot * rel;
            if l.contact {
                l.tip.z = self.terrain.height_at(l.tip.x);
                l.foothold = l.tip;
            }
        }
    }

    /// A standing foot steps to `to` (its z is replaced by the terrain's height): it lifts to
    /// clear the terrain under its path, moves, and is placed. Checks the swing phase with the
    /// foot raised at the end of its path; returns the energy of the lift.
    fn step_foot(
        &self,
        state: &State,
        next: &mut State,
        i: usize,
        to: V3,
    ) -> Result<f64, Violation> {
        let from = state.limbs[i].tip;
        let ground = self.terrain.height_at(to.x);
        let apex = self.terrain.max_height(from.x, to.x) + self.cfg.increments.swing_clearance;
        let limb = self.robot.limbs[i].id;
        let lifted_from = V3::new(from.x, from.y, apex.max(from.z));
        let lifted_to = V3::new(to.x, to.y, apex.max(from.z));
        let m = &self.robot.limbs[i];
        solve_limb(
            &self.robot.limb_model,
            m,
            &state.body_pos,
            &state.body_rot,
            &lifted_from,
        )
        .map_err(|e| {
            violation(
                Constraint::KinematicLimit,
                format!("limb {limb} lifting: {e}"),
            )
        })?;
        let mut swing = next.clone();
        swing.limbs[i].tip = lifted_to;
        swing.limbs[i].contact = false;
        self.check(&mut swing, None).map_err(|v| Violation {
            constraint: v.constraint,
            detail: format!("while limb {limb} swings: {}", v.detail),
        })?;
        next.limbs[i].tip = V3::new(to.x, to.y, ground);
        next.limbs[i].contact = true;
        next.limbs[i].foothold = next.limbs[i].tip;
        Ok(self.lift_work(apex - from.z))
    }

    /// A raised tip moving from `a` to `b` must stay above the terrain under its path.
    fn clear_path(&self, limb: u8, a: &V3, b: &V3) -> Result<(), Violation> {
        let top = self.terrain.max_height(a.x, b.x);
        let low = a.z.min(b.z);
        if low < top - self.cfg.contact_tolerance {
            return Err(violation(
                Constraint::TerrainInterference,
                format!("limb {limb} tip at z {low:.4} m would strike terrain {top:.4} m high"),
            ));
        }
        Ok(())
    }

    /// Solves every limb and runs the checks; on success `next.limbs[..].pose` are current.
    /// With `prev`, the joint work from `prev` is added to the energy.
    fn check(&self, next: &mut State, prev: Option<&State>) -> Result<(), Violation> {
        let model = &self.robot.limb_model;
        // Kinematic limits.
        for (m, l) in self.robot.limbs.iter().zip(next.limbs.iter_mut()) {
            l.pose = solve_limb(model, m, &next.body_pos, &next.body_rot, &l.tip).map_err(|e| {
                violation(Constraint::KinematicLimit, format!("limb {}: {e}", m.id))
            })?;
        }
        // Terrain interference.
        let body_pose = to_pose(&next.body_pos, &next.body_rot);
        let (lo, hi, zmin) = self.body_extent(next);
        for (p, c) in self.terrain.boxes_near(lo, hi, zmin) {
            if hit(&body_pose, &self.body_shape, p, c) {
                return Err(violation(
                    Constraint::TerrainInterference,
                    "the body penetrates the terrain",
                ));
            }
        }
        let r = model.radius;
        for (m, l) in self.robot.limbs.iter().zip(&next.limbs) {
            let pose = &l.pose;
            let shank_end = if l.contact {
                let dir = pose.knee - pose.tip;
                let n = dir.norm();
                if n > FOOT_CLEARANCE_RADII * r {
                    pose.tip + dir * (FOOT_CLEARANCE_RADII * r / n)
                } else {
                    pose.knee
                }
            } else {
                pose.tip
            };
            for (name, a, b) in [
                ("thigh", pose.hip, pose.knee),
                ("shank", pose.knee, shank_end),
            ] {
                if self.segment_hits_terrain(&a, &b, r) {
                    return Err(violation(
                        Constraint::TerrainInterference,
                        format!("limb {} {name} penetrates the terrain", m.id),
                    ));
                }
            }
            if !l.contact
                && pose.tip.z < self.terrain.height_at(pose.tip.x) - self.cfg.contact_tolerance
            {
                return Err(violation(
                    Constraint::TerrainInterference,
                    format!("limb {} tip is below the terrain", m.id),
                ));
            }
        }
        // Limb interference: limbs against the body, and limbs on the same side against each other.
        let segs: Vec<[(V3, V3); 2]> = next
            .limbs
            .iter()
            .map(|l| {
                let p = &l.pose;
                let d = p.knee - p.hip;
                let n = d.norm().max(1e-12);
                let start = p.hip + d * ((HIP_CLEARANCE_RADII * r).min(n) / n);
                [(start, p.knee), (p.knee, p.tip)]
            })
            .collect();
        for (m, s) in self.robot.limbs.iter().zip(&segs) {
            for (name, (a, b)) in [("thigh", s[0]), ("shank", s[1])] {
                let cap = Capsule::new(to_vec(&a), to_vec(&b), r as f32);
                if hit(&body_pose, &self.body_shape, &Pose::IDENTITY, &cap) {
                    return Err(violation(
                        Constraint::LimbInterference,
                        format!("limb {} {name} hits the body", m.id),
                    ));
                }
            }
        }
        for i in 0..segs.len() {
            for j in (i + 1)..segs.len() {
                if let Some(detail) = self.limbs_collide(i, j, &segs[i], &segs[j], r) {
                    return Err(violation(Constraint::LimbInterference, detail));
                }
            }
        }
        // Static stability.
        let (com, mass) = self.centre_of_mass(next);
        let support: Vec<(usize, V3)> = next
            .limbs
            .iter()
            .enumerate()
            .filter(|(_, l)| l.contact)
            .map(|(i, l)| (i, l.tip))
            .collect();
        let margin = support_margin(&support, &com);
        if margin < self.cfg.stability_margin {
            return Err(violation(
                Constraint::StaticStability,
                if support.len() < 3 {
                    format!("{} feet support the robot", support.len())
                } else {
                    format!(
                        "centre of mass {margin:.4} m inside the support polygon, margin {:.4} m",
                        self.cfg.stability_margin
                    )
                },
            ));
        }
        // Actuator saturation.
        let forces = contact_forces(&support, &com, mass * self.cfg.gravity);
        let mut work = 0.0;
        for (i, (m, l)) in self.robot.limbs.iter().zip(&next.limbs).enumerate() {
            let f = forces
                .iter()
                .find(|(k, _)| *k == i)
                .map_or(V3::zeros(), |(_, f)| V3::new(0.0, 0.0, *f));
            let tau = l.pose.torques(model, &f, self.cfg.gravity);
            for (k, joint) in model.joints().iter().enumerate() {
                if tau[k].abs() > joint.torque {
                    return Err(violation(
                        Constraint::ActuatorSaturation,
                        format!(
                            "limb {} {} torque {:.3} N m beyond {:.3}",
                            m.id,
                            JOINT_NAMES[k],
                            tau[k].abs(),
                            joint.torque
                        ),
                    ));
                }
                if let Some(p) = prev {
                    work += tau[k].abs() * (l.pose.q[k] - p.limbs[i].pose.q[k]).abs();
                }
            }
        }
        next.energy += work;
        // Power.
        if next.energy > self.cfg.energy.budget {
            return Err(violation(
                Constraint::Power,
                format!(
                    "energy {:.2} J beyond the budget {:.2} J",
                    next.energy, self.cfg.energy.budget
                ),
            ));
        }
        Ok(())
    }

    fn body_extent(&self, s: &State) -> (f64, f64, f64) {
        let b = &self.robot.body;
        let (mut lo, mut hi, mut zmin) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY);
        for sx in [-0.5, 0.5] {
            for sy in [-0.5, 0.5] {
                for sz in [-0.5, 0.5] {
                    let c = s.body_pos
                        + s.body_rot * V3::new(sx * b.length, sy * b.width, sz * b.height);
                    lo = lo.min(c.x);
                    hi = hi.max(c.x);
                    zmin = zmin.min(c.z);
                }
            }
        }
        (lo, hi, zmin)
    }

    fn segment_hits_terrain(&self, a: &V3, b: &V3, r: f64) -> bool {
        let lo = a.x.min(b.x) - r;
        let hi = a.x.max(b.x) + r;
        let zmin = a.z.min(b.z) - r;
        let mut boxes = self.terrain.boxes_near(lo, hi, zmin).peekable();
        if boxes.peek().is_none() {
            return false;
        }
        let cap = Capsule::new(to_vec(a), to_vec(b), r as f32);
        boxes.any(|(p, c)| hit(&Pose::IDENTITY, &cap, p, c))
    }

    fn limbs_collide(
        &self,
        i: usize,
        j: usize,
        a: &[(V3, V3); 2],
        b: &[(V3, V3); 2],
        r: f64,
    ) -> Option<String> {
        let bounds = |s: &[(V3, V3); 2]| {
            let mut lo = s[0].0;
            let mut hi = s[0].0;
            for p in [s[0].1, s[1].0, s[1].1] {
                lo = lo.inf(&p);
                hi = hi.sup(&p);
            }
            (lo, hi)
        };
        let (alo, ahi) = bounds(a);
        let (blo, bhi) = bounds(b);
        let gap = 2.0 * r;
        if (0..3).any(|k| alo[k] > bhi[k] + gap || blo[k] > ahi[k] + gap) {
            return None;
        }
        for (sa, na) in a.iter().zip(["thigh", "shank"]) {
            for (sb, nb) in b.iter().zip(["thigh", "shank"]) {
                let ca = Capsule::new(to_vec(&sa.0), to_vec(&sa.1), r as f32);
                let cb = Capsule::new(to_vec(&sb.0), to_vec(&sb.1), r as f32);
                if hit(&Pose::IDENTITY, &ca, &Pose::IDENTITY, &cb) {
                    return Some(format!(
                        "limb {} {na} hits limb {} {nb}",
                        self.robot.limbs[i].id, self.robot.limbs[j].id
                    ));
                }
            }
        }
        None
    }

    /// The whole robot's centre of mass (limbs included) and mass.
    pub fn centre_of_mass(&self, s: &State) -> (V3, f64) {
        let model = &self.robot.limb_model;
        let mut moment = s.body_pos * self.robot.body.mass;
        let mut mass = self.robot.body.mass;
        for l in &s.limbs {
            let (mm, m) = l.pose.mass_moment(model);
            moment += mm;
            mass += m;
        }
        (moment / mass, mass)
    }
}

fn placeholder_pose(tip: V3) -> LimbPose {
    LimbPose {
        hip: tip,
        knee: tip,
        tip,
        q: [0.0; 3],
        yaw_axis: V3::z(),
        pitch_axis: V3::y(),
    }
}

fn yaw_of(q: &UnitQuaternion<f64>) -> f64 {
    q.euler_angles().2
}

fn to_vec(v: &V3) -> Vector {
    Vector::new(v.x as f32, v.y as f32, v.z as f32)
}

fn to_pose(p: &V3, q: &UnitQuaternion<f64>) -> Pose {
    let r = Rot3::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32);
    Pose::from_parts(to_vec(p), r)
}

fn hit(
    p1: &Pose,
    s1: &dyn parry3d::shape::Shape,
    p2: &Pose,
    s2: &dyn parry3d::shape::Shape,
) -> bool {
    // Every pair we test (cuboid and capsule) is supported; an unsupported pair counts as a hit
    // so that it can never let a plan through unchecked.
    intersection_test(p1, s1, p2, s2).map_or(true, |r| r.intersecting)
}

/// Signed distance of `com` (projected on x-y) inside the convex hull of the support points;
/// negative outside, `-inf` with fewer than three points or a degenerate hull.
pub fn support_margin(support: &[(usize, V3)], com: &V3) -> f64 {
    if support.len() < 3 {
        return f64::NEG_INFINITY;
    }
    let mut pts: Vec<(f64, f64)> = support.iter().map(|(_, p)| (p.x, p.y)).collect();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| {
        (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
    };
    let mut hull: Vec<(f64, f64)> = Vec::with_capacity(pts.len() * 2);
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &(f64, f64)>> = if pass == 0 {
            Box::new(pts.iter())
        } else {
            Box::new(pts.iter().rev())
        };
        for &p in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    if hull.len() < 3 {
        return f64::NEG_INFINITY;
    }
    let c = (com.x, com.y);
    let mut margin = f64::INFINITY;
    for k in 0..hull.len() {
        let a = hull[k];
        let b = hull[(k + 1) % hull.len()];
        let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
        if len < 1e-12 {
            continue;
        }
        margin = margin.min(cross(a, b, c) / len);
    }
    margin
}

/// Minimum-norm vertical contact forces balancing `weight` at `com`: force and the two moments
/// about horizontal axes. Returns (limb index, upward force in newtons).
pub fn contact_forces(support: &[(usize, V3)], com: &V3, weight: f64) -> Vec<(usize, f64)> {
    // A f = b with rows [1 ..], [x_i - cx ..], [y_i - cy ..]; f = A^T (A A^T)^-1 b.
    let mut aat = Matrix3::zeros();
    for (_, p) in support {
        let row = V3::new(1.0, p.x - com.x, p.y - com.y);
        aat += row * row.transpose();
    }
    let b = V3::new(weight, 0.0, 0.0);
    let Some(inv) = aat.try_inverse() else {
        return support.iter().map(|(i, _)| (*i, f64::INFINITY)).collect();
    };
    let lambda = inv * b;
    support
        .iter()
        .map(|(i, p)| (*i, V3::new(1.0, p.x - com.x, p.y - com.y).dot(&lambda)))
        .collect()
}
