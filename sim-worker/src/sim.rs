//! The quasi-static simulator: executes a plan module by module and stops at the first violated
//! constraint. Evaluation is a pure function of (robot, terrain, settings, plan).
//!
//! Feet are spheres of the limbs' radius r: a standing foot's centre (the limb's tip) is r above
//! its contact point on a tread, at least r from the tread's edges.
//!
//! Module semantics (each a fixed increment from [`Increments`]):
//! - body translation (001-006): along the world axes turned by the body's yaw; body rotation
//!   (011-016): about the body's own axes through its centre. Supporting feet stay put, raised
//!   limbs move with the body. The motion is checked along a grid (see below).
//! - limb N +-x, +-y (N01-N04) and to initial position (N10) on a standing foot: a step, in four
//!   phases, each checked with the same constraints as any pose: **lift** (the foot unloads: the
//!   other legs alone hold the robot in the pose it had), **swing** (the foot rises to
//!   `swing_clearance` above the highest terrain under its path, travels, and descends; checked
//!   along the grid against terrain, body and the other limbs, with the three-legged stance at
//!   every checked pose), **place** (the foot touches its target,
//!   still unloaded; the foothold must be r from the tread's edges) and **end** (all feet load).
//!   A raised foot or a manipulator's tip moves straight at its height (a swing).
//! - limb N +z (N05): lifts a standing foot off (lift, then swing up) or raises a raised tip.
//!   Limb N -z (N06): lowers a raised tip by one increment or until it touches the terrain, where
//!   a leg's foot is placed and stands. On a standing foot it is inapplicable.
//! - drive and turn (051-056) move the whole robot on wheels; grasp/release toggle holding an
//!   object; video on/off, laser scan, recharge, communicate and sleep only spend (or regain)
//!   energy. Each is inapplicable when the robot lacks what it needs or the state forbids it.
//!
//! Motions (the body's, a tip's) are laid on a grid of poses an eighth of the limb radius apart
//! (the distance the fastest tip or body corner moves); every grid pose passes the checks, but
//! only those [`advance`]'s certificates do not cover are checked: from a checked pose, the poses
//! that motion bounds prove clear of every constraint are skipped (conservative advancement).
//!
//! Every checked pose runs these checks in order, stopping at the first violation: kinematic
//! limits, terrain interference (exact distances in f64: limb capsules at least r less the
//! contact tolerance from the terrain, the body `body_clearance` from it, footholds r from tread
//! edges), limb interference (limbs against the body and each other), static stability (the
//! centre of mass `stability_margin` inside the support polygon), actuator saturation (no
//! distribution of pushing contact forces in the friction cone holds the robot with every joint
//! within its torque limit, see [`crate::support`]); power is checked at the end of each module.
//!
//! Energy: per module `energy.per_module` plus the module's own cost, plus, over each sub-step,
//! the larger of the joint work (sum of |mean torque x joint travel|) and the work against gravity
//! (weight times the rise of the centre of mass). Lowering returns nothing.

use crate::config::SimConfig;
use crate::kinematics::{LimbPose, V3};
use crate::robot::{LimbRole, RobotModel};
use crate::terrain::{Step, Terrain, TerrainSpec, Tread};
use nalgebra::UnitQuaternion;
use selfplan_proto::{Axis, Constraint, Evaluation, Inventory, ModuleId, ModuleKind, Sign, Stop};

mod advance;
mod constraints;
mod goal;
mod motion;
mod probe;
mod start;

pub use goal::GOAL_LEVEL_TOLERANCE;

pub use probe::{Figures, Phase, Probe};
pub use start::StartState;

use constraints::Memo;

/// The state of the robot between modules.
#[derive(Debug, PartialEq)]
pub struct State {
    pub body_pos: V3,
    pub body_rot: UnitQuaternion<f64>,
    /// Tips (world) and poses, in the robot's limb order (inline for up to six limbs: a state
    /// is copied at every sub-step, without allocating).
    pub limbs: Limbs,
    pub holding: bool,
    pub video_on: bool,
    /// Energy spent so far, joules.
    pub energy: f64,
    /// The whole robot's centre of mass at the last checked pose.
    pub com: V3,
    /// The figures of the last checked pose.
    pub figures: Figures,
}

impl Clone for State {
    /// One copy of the limbs' block (the derived clone copies them one field at a time, and a
    /// state is cloned for every module and every stretch that may be taken back).
    fn clone(&self) -> State {
        State {
            limbs: Limbs::from_slice(&self.limbs),
            ..*self
        }
    }
}

/// The limbs of a [`State`].
pub type Limbs = smallvec::SmallVec<[LimbState; INLINE_LIMBS]>;

/// Limbs a [`State`] holds without allocating (the paper's robot has six).
pub const INLINE_LIMBS: usize = 6;

/// One limb's tip and whether it stands on the terrain.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LimbState {
    /// The tip: for a leg, the foot sphere's centre (r above its contact point when standing).
    pub tip: V3,
    /// Whether the foot stands (and carries load).
    pub contact: bool,
    /// Where the foot last stood: its contact point on the terrain.
    pub foothold: V3,
    /// The terrain's normal at that contact (unit, pointing out of the terrain).
    pub normal: V3,
    pub pose: LimbPose,
    /// Joint torques at the last checked pose, newton metres.
    pub tau: [f64; 3],
    /// The contact force the terrain gives a standing foot at the last checked pose, newtons
    /// (world frame; zero for a limb that does not stand).
    pub force: V3,
}

/// A violated constraint while applying a module.
#[derive(Clone, Debug, PartialEq)]
pub struct Violation {
    pub constraint: Constraint,
    pub detail: String,
}

pub(crate) fn violation(constraint: Constraint, detail: impl Into<String>) -> Violation {
    Violation {
        constraint,
        detail: detail.into(),
    }
}

/// Where a run starts.
#[derive(Clone, Copy, Debug)]
pub enum Resume<'a> {
    /// The start pose.
    Start,
    /// The state after the plan's first `genes` genes, as a run of a plan with the same first
    /// `genes` genes left it (none of them stopped it or reached the goal).
    After { genes: usize, state: &'a State },
}

/// The result of a run: the evaluation and the final state (after the last gene executed).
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
    #[error("the goal asks for the feet on the top tread, but the terrain has no steps")]
    NoTopTread,
    #[error(transparent)]
    Macro(selfplan_proto::MacroError),
    /// The modules a robot already executed cannot be executed on this terrain: the robot
    /// cannot be where they would have left it.
    #[error(
        "executed module #{} ({}) of {executed} cannot run here: {}: {}",
        stop.module_index + 1,
        stop.module,
        stop.constraint,
        stop.detail
    )]
    PrefixStops { executed: usize, stop: Box<Stop> },
    /// A start given as measured (`plan --start-state`) that cannot be a start.
    #[error("the start state: {detail}")]
    BadStartState { detail: String },
}

/// Ids up to this value are looked up in a dense table.
const DENSE_IDS: usize = 1024;
/// Length of the thigh near the hip that is not tested against the body, in capsule radii.
pub(crate) const HIP_CLEARANCE_RADII: f64 = 2.5;
/// Positions closer than this are the same (sums of increments are not exact in binary).
pub(crate) const POSITION_EPS: f64 = 1e-9;

/// Which parts of the robot moved since the last checked pose.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Scope {
    /// Nothing moved; only the support changed (a foot unloads or loads).
    Support,
    /// Only this limb moved.
    Limb(usize),
    /// The body moved (and with it every limb's posture).
    All,
}

/// What a check of a pose must establish.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Proof {
    /// Nothing: every constraint is tested.
    Unknown,
    /// A certificate covers the pose (it ends a stretch [`advance`] certified): terrain and
    /// limb interference are proved, so their tests are skipped; the check solves the limbs,
    /// measures every figure (the body's clearance among them) and tests stability and
    /// actuator saturation, whose figures it computes anyway.
    Certified,
}

type Observer<'o> = dyn FnMut(&Probe) + 'o;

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
    /// The tread every foot must stand on for the goal, when the goal asks for it.
    goal_tread: Option<Tread>,
    /// On boxes or a map, the height every foot must stand at for the goal (the terrain's under
    /// the goal), when the goal asks for the feet on the top.
    goal_level: Option<f64>,
    d0: f64,
    /// The grid of a motion: the distance a tip or a body corner moves between two grid poses,
    /// metres (see [`advance`]).
    substep: f64,
    /// Whether motions skip the grid poses a certificate covers ([`advance`]); otherwise every
    /// grid pose is checked.
    advance: bool,
    /// The hip-to-tip distances of the knee at the ends of its range: most folded, most open.
    knee_reach: (f64, f64),
    /// Where a thigh's interference segment starts, as a fraction of the thigh from the hip
    /// ([`HIP_CLEARANCE_RADII`] radii, at most the whole thigh).
    thigh_start: f64,
}

impl Simulator {
    /// Builds a simulator on a terrain of steps alone. `inventory` gives each module id its
    /// meaning; the coordinator has already validated robot, terrain and settings.
    pub fn new(
        robot: RobotModel,
        cfg: SimConfig,
        steps: &[Step],
        inventory: &Inventory,
    ) -> Result<Simulator, SimError> {
        Simulator::with_terrain(robot, cfg, &TerrainSpec::of_steps(steps), inventory)
    }

    /// Builds a simulator on any terrain (steps, boxes, an elevation map).
    pub fn with_terrain(
        robot: RobotModel,
        cfg: SimConfig,
        spec: &TerrainSpec,
        inventory: &Inventory,
    ) -> Result<Simulator, SimError> {
        if !robot.limbs.iter().any(|l| l.role == LimbRole::Leg) {
            return Err(SimError::NoLegs);
        }
        let terrain = Terrain::new(spec);
        let goal_tread = match (
            cfg.feet_goal.on_top_tread && spec.is_profile(),
            spec.steps.last(),
            terrain.profile(),
        ) {
            (false, _, _) => None,
            (true, Some(last), Some(p)) => Some(p.tread_at(last.at)),
            (true, _, _) => return Err(SimError::NoTopTread),
        };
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
        let substep = robot.limb_model.radius * advance::GRID_RADII;
        let mut sim = Simulator {
            macros,
            start: State {
                body_pos: V3::zeros(),
                body_rot: UnitQuaternion::identity(),
                limbs: Limbs::new(),
                holding: false,
                video_on: false,
                energy: 0.0,
                com: V3::zeros(),
                figures: Figures::UNKNOWN,
            },
            robot,
            cfg,
            terrain,
            kinds,
            body_target: V3::zeros(),
            tip_targets: Vec::new(),
            goal_tread,
            goal_level: None,
            d0: 0.0,
            substep,
            advance: true,
            knee_reach: (0.0, 0.0),
            thigh_start: 0.0,
        };
        let m = &sim.robot.limb_model;
        sim.thigh_start = if m.thigh > 0.0 {
            (HIP_CLEARANCE_RADII * m.radius).min(m.thigh) / m.thigh
        } else {
            1.0
        };
        let reach = |k: f64| {
            (m.thigh * m.thigh + m.shank * m.shank + 2.0 * m.thigh * m.shank * k.cos())
                .max(0.0)
                .sqrt()
        };
        sim.knee_reach = (reach(m.knee.max), reach(m.knee.min));
        let start = sim.start_state()?;
        if sim.terrain.has_solids() && sim.cfg.feet_goal.on_top_tread {
            let (x, y) = sim
                .cfg
                .goal_disk
                .map_or((sim.cfg.goal_x, start.body_pos.y), |g| (g.x, g.y));
            sim.goal_level = Some(sim.ground_at(x, y));
        }
        if let Some(g) = sim.cfg.goal_disk {
            sim.targets_in_plane(&start, g);
            sim.d0 = sim.distance(&start);
            sim.start = start;
            return Ok(sim);
        }
        let dx = sim.cfg.goal_x - start.body_pos.x;
        sim.body_target = V3::new(
            sim.cfg.goal_x,
            start.body_pos.y,
            sim.ground_at(sim.cfg.goal_x, start.body_pos.y) + sim.cfg.start.height,
        );
        let r = sim.robot.limb_model.radius;
        let least_x = match (sim.goal_tread, sim.cfg.feet_goal.past_x) {
            (Some(t), Some(x)) => (t.x0 + r).max(x),
            (Some(t), None) => t.x0 + r,
            (None, Some(x)) => x,
            (None, None) => f64::NEG_INFINITY,
        };
        sim.tip_targets = sim.leg_targets(&start, |p| {
            let x = (p.x + dx).max(least_x + r);
            V3::new(x, p.y, sim.ground_at(x, p.y))
        });
        sim.d0 = sim.distance(&start);
        sim.start = start;
        Ok(sim)
    }

    fn start_state(&self) -> Result<State, SimError> {
        let s = &self.cfg.start;
        let body_pos = V3::new(s.x, s.y, self.ground_at(s.x, s.y) + s.height);
        let body_rot = if s.yaw == 0.0 {
            UnitQuaternion::from_axis_angle(&V3::y_axis(), s.pitch)
        } else {
            UnitQuaternion::from_axis_angle(&V3::z_axis(), s.yaw)
                * UnitQuaternion::from_axis_angle(&V3::y_axis(), s.pitch)
        };
        self.checked_start(body_pos, body_rot, 0.0, |m, home| {
            let i = self
                .robot
                .limbs
                .iter()
                .position(|l| l.id == m.id)
                .unwrap_or(0);
            let rest = self
                .rest_at(i, home.x, home.y)
                .map_err(|v| SimError::BadStart {
                    constraint: v.constraint,
                    detail: v.detail,
                })?;
            Ok((V3::new(home.x, home.y, rest.z), rest.normal))
        })
    }

    /// A start with the body at `body_pos`, turned `body_rot`, `energy` spent: every leg
    /// standing with its tip where `leg_tip` puts it (given the leg and the tip's home under the
    /// body), manipulators at home; refused unless every foothold is clear of tread edges and
    /// the pose meets every constraint.
    fn checked_start(
        &self,
        body_pos: V3,
        body_rot: UnitQuaternion<f64>,
        energy: f64,
        mut leg_tip: impl FnMut(&crate::robot::LimbMount, V3) -> Result<(V3, V3), SimError>,
    ) -> Result<State, SimError> {
        let r = self.robot.limb_model.radius;
        let limbs = self
            .robot
            .limbs
            .iter()
            .map(|m| {
                let home = body_pos + body_rot * (V3::from(m.mount) + V3::from(m.home));
                let contact = m.role == LimbRole::Leg;
                let (tip, normal) = if contact {
                    leg_tip(m, home)?
                } else {
                    (home, V3::z())
                };
                Ok(LimbState {
                    tip,
                    contact,
                    foothold: foothold_of(&tip, &normal, r),
                    normal,
                    pose: placeholder_pose(tip),
                    tau: [0.0; 3],
                    force: V3::zeros(),
                })
            })
            .collect::<Result<Limbs, SimError>>()?;
        let mut state = State {
            body_pos,
            body_rot,
            limbs,
            holding: false,
            video_on: false,
            energy,
            com: body_pos,
            figures: Figures::UNKNOWN,
        };
        let bad = |v: Violation| SimError::BadStart {
            constraint: v.constraint,
            detail: v.detail,
        };
        for i in 0..state.limbs.len() {
            if state.limbs[i].contact {
                self.check_foothold(&state, i).map_err(bad)?;
            }
        }
        self.check(&mut state, Scope::All, Proof::Unknown, &mut Memo::default())
            .map_err(|(v, _)| bad(v))?;
        Ok(state)
    }

    /// This simulator with the robot where `prefix` leaves it (a robot that has executed those
    /// modules): plans then run from that state, and every figure of a plan `p` is that of
    /// `prefix ++ p` from the start (fitness, energy, distance, whether it reached the goal),
    /// with the executed count and a stop's module index counted from the end of `prefix`.
    /// The distance and the goal stay those of the original start. A prefix that reaches the
    /// goal on the way leaves the robot at the goal. Refused when a module of `prefix` violates
    /// a constraint here.
    pub fn started_after(mut self, prefix: &[ModuleId]) -> Result<Simulator, SimError> {
        if prefix.is_empty() {
            return Ok(self);
        }
        let outcome = self.run(prefix, |_, _| {});
        if let Some(stop) = outcome.evaluation.stop {
            return Err(SimError::PrefixStops {
                executed: prefix.len(),
                stop: Box::new(stop),
            });
        }
        self.start = outcome.state;
        Ok(self)
    }

    /// This simulator checking every grid pose of every motion, skipping none: the reference
    /// conservative advancement is held to ([`advance`]). Slower; the same constraints.
    pub fn with_every_grid_pose(mut self) -> Simulator {
        self.advance = false;
        self
    }

    /// This simulator with its motions' grid `radii` limb radii apart (the default is
    /// an eighth); a finer grid checks more poses.
    pub fn with_grid(mut self, radii: f64) -> Simulator {
        self.substep = self.robot.limb_model.radius * radii;
        self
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

    /// The tread the goal asks every foot to stand on, if it does.
    pub fn goal_tread(&self) -> Option<Tread> {
        self.goal_tread
    }

    /// The state before the first module.
    pub fn start(&self) -> &State {
        &self.start
    }

    /// Evaluates a plan: fitness, executed prefix, energy, distance and why it stopped.
    pub fn evaluate(&self, plan: &[ModuleId]) -> Evaluation {
        self.run_traced(plan, &mut |_, _| {}).evaluation
    }

    /// Runs a plan, calling `observe(i, state)` after each executed module `i` (0-based; a
    /// macro's constituents each report with the macro's index).
    pub fn run(&self, plan: &[ModuleId], mut observe: impl FnMut(usize, &State)) -> Outcome {
        self.run_traced(plan, &mut |i, p: &Probe| {
            if p.phase == Phase::End && !p.violated {
                observe(i, p.state);
            }
        })
    }

    /// Runs a plan, reporting every checked phase of every module (and the pose that violated a
    /// constraint, last) as `observe(gene index, probe)`.
    pub fn run_traced(&self, plan: &[ModuleId], observe: &mut dyn FnMut(usize, &Probe)) -> Outcome {
        self.run_from(Resume::Start, plan, observe, &mut |_, _| {})
            .0
    }

    /// Runs `plan` from `from`: the start pose, or the state a run of the same plan had after
    /// its first `genes` genes (executed without a stop and short of the goal; see
    /// [`crate::incremental`]). `observe` sees every checked phase of the genes run, `passed(n,
    /// state)` the state after each gene `n - 1` that ran through without reaching the goal.
    /// Returns the outcome, the same bits as a run from the start, and the modules applied.
    pub fn run_from(
        &self,
        from: Resume<'_>,
        plan: &[ModuleId],
        observe: &mut dyn FnMut(usize, &Probe),
        passed: &mut dyn FnMut(usize, &State),
    ) -> (Outcome, u64) {
        let (mut a, first) = match from {
            Resume::Start => (self.start.clone(), 0),
            Resume::After { genes, state } => (state.clone(), genes.min(plan.len())),
        };
        // Two states, each module applied from one into the other: a module's state is copied
        // once, never moved.
        let mut b = a.clone();
        let (mut state, mut spare) = (&mut a, &mut b);
        let mut executed = u32::try_from(first).unwrap_or(u32::MAX);
        let mut applied = 0u64;
        let mut stop = None;
        let mut reached = first == 0 && self.reached(state);
        let mut memo = Memo::default();
        if !reached {
            'genes: for (i, &id) in plan.iter().enumerate().skip(first) {
                // A macro runs as its constituents in order; it stops at the first that violates
                // a constraint, keeping the state (and so the credit) of those before it.
                let one = [id];
                let (parts, is_macro) = match self.macros.get(&id) {
                    Some(m) => (m.as_slice(), true),
                    None => (&one[..], false),
                };
                for (k, &part) in parts.iter().enumerate() {
                    applied += 1;
                    spare.clone_from(state);
                    let observe = &mut |p: &Probe| observe(i, p);
                    match self.apply_memo_into(state, spare, part, observe, &mut memo) {
                        Ok(()) => {
                            std::mem::swap(&mut state, &mut spare);
                            if self.reached(state) {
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
                passed(i + 1, state);
            }
        }
        let distance = self.distance(state);
        let w = &self.cfg.fitness;
        let fitness = w.distance * (self.d0 - distance) - w.power * state.energy
            + if reached { w.goal } else { 0.0 };
        let outcome = Outcome {
            evaluation: Evaluation {
                fitness,
                executed,
                reached,
                energy: state.energy,
                distance,
                stop,
            },
            state: state.clone(),
        };
        (outcome, applied)
    }

    /// Whether `id` is a macro module (it runs as its constituents).
    pub fn is_macro(&self, id: ModuleId) -> bool {
        self.macros.contains_key(&id)
    }

    fn kind_of(&self, id: ModuleId) -> Option<ModuleKind> {
        self.kinds.get(usize::from(id.get())).copied().flatten()
    }

    /// Applies one module to `state`, returning the checked next state.
    pub fn apply(&self, state: &State, id: ModuleId) -> Result<State, Violation> {
        self.apply_observed(state, id, &mut |_| {})
    }

    /// Applies one module, reporting each checked phase (and a violating pose) to `observe`.
    pub fn apply_observed(
        &self,
        state: &State,
        id: ModuleId,
        observe: &mut Observer<'_>,
    ) -> Result<State, Violation> {
        let mut next = state.clone();
        self.apply_memo_into(state, &mut next, id, observe, &mut Memo::default())
            .map(|()| next)
    }

    /// [`Simulator::apply_observed`] into `next`, a copy of `state` (left as the module left
    /// it), with what the checks of earlier modules left to reuse (keyed by bits, so the same
    /// result as a fresh memo).
    fn apply_memo_into(
        &self,
        state: &State,
        next: &mut State,
        id: ModuleId,
        observe: &mut Observer<'_>,
        memo: &mut Memo,
    ) -> Result<(), Violation> {
        let mut ctx = Ctx { id, observe, memo };
        let result = self.apply_into(state, next, &mut ctx);
        if let Err((_, pose)) = &result {
            let (st, figures) = match pose {
                Some(b) => (&b.0, b.1),
                None => (state, state.figures),
            };
            (ctx.observe)(&Probe {
                phase: Phase::End,
                state: st,
                figures,
                module: id,
                violated: true,
                path: None,
            });
        }
        result.map_err(|(v, _)| v)
    }

    /// Applies `ctx.id` to `state` in `next`, which holds a copy of `state` (the caller's
    /// buffer: a run moves no state from module to module).
    fn apply_into(
        &self,
        state: &State,
        next: &mut State,
        ctx: &mut Ctx<'_, '_>,
    ) -> Result<(), Failed> {
        let id = ctx.id;
        let kind = self.kind_of(id).ok_or_else(|| {
            (
                violation(
                    Constraint::Inapplicable,
                    format!("module {id} is not in the inventory"),
                ),
                None,
            )
        })?;
        let inc = &self.cfg.increments;
        let en = &self.cfg.energy;
        next.energy += en.per_module;
        let plain = |v: Violation| (v, None);
        match kind {
            ModuleKind::BodyTranslate { axis, sign } => {
                let mut d = V3::zeros();
                d[axis.index()] = sign.factor() * inc.body_translation;
                let yaw = yaw_of(&state.body_rot);
                let delta = UnitQuaternion::from_axis_angle(&V3::z_axis(), yaw) * d;
                self.move_body(next, delta, V3::z_axis(), 0.0, ctx)?;
            }
            ModuleKind::BodyRotate { axis, sign } => {
                let ax = match axis {
                    Axis::X => V3::x_axis(),
                    Axis::Y => V3::y_axis(),
                    Axis::Z => V3::z_axis(),
                };
                self.move_body(
                    next,
                    V3::zeros(),
                    ax,
                    sign.factor() * inc.body_rotation,
                    ctx,
                )?;
            }
            ModuleKind::LimbTranslate { limb, axis, sign } => {
                let i = self.limb(limb).map_err(plain)?;
                let mut d = V3::zeros();
                d[axis.index()] = sign.factor() * inc.limb_translation;
                let yaw = yaw_of(&state.body_rot);
                let delta = UnitQuaternion::from_axis_angle(&V3::z_axis(), yaw) * d;
                let leg = self.robot.limbs[i].role == LimbRole::Leg;
                let tip = state.limbs[i].tip;
                let r = self.robot.limb_model.radius;
                match (axis, sign, state.limbs[i].contact) {
                    (Axis::Z, Sign::Neg, true) => {
                        return Err(plain(violation(
                            Constraint::Inapplicable,
                            format!("limb {limb} -z: the foot already stands on the terrain"),
                        )));
                    }
                    (Axis::Z, _, true) => {
                        self.lift_off(next, i, ctx)?;
                        self.travel(next, i, &[tip + delta], ctx)?;
                    }
                    (Axis::Z, Sign::Neg, false) => {
                        let ground = self
                            .terrain
                            .rest(tip.x, tip.y, r)
                            .map_or(f64::NEG_INFINITY, |rest| rest.z);
                        let z = (tip.z + delta.z).max(ground);
                        let to = V3::new(tip.x, tip.y, z);
                        let touches = leg && z <= ground;
                        self.travel(next, i, &[to], ctx)?;
                        if touches {
                            self.touch_down(next, i, ctx)?;
                        }
                    }
                    (Axis::Z, Sign::Pos, false) | (_, _, false) => {
                        self.travel(next, i, &[tip + delta], ctx)?;
                    }
                    (_, _, true) => {
                        self.step_foot(next, i, tip + delta, ctx)?;
                    }
                }
            }
            ModuleKind::LimbHome { limb } => {
                let i = self.limb(limb).map_err(plain)?;
                let m = &self.robot.limbs[i];
                let mut home =
                    state.body_pos + state.body_rot * (V3::from(m.mount) + V3::from(m.home));
                let tip = state.limbs[i].tip;
                if m.role == LimbRole::Leg {
                    let planar = ((home.x - tip.x).powi(2) + (home.y - tip.y).powi(2)).sqrt();
                    if planar < 1e-3 && state.limbs[i].contact {
                        return Err(plain(violation(
                            Constraint::Inapplicable,
                            format!("limb {limb} is already at its initial position"),
                        )));
                    }
                    if state.limbs[i].contact {
                        self.step_foot(next, i, home, ctx)?;
                    } else {
                        // A raised foot goes over its home, then down to the terrain.
                        home.z = self.rest_at(i, home.x, home.y).map_err(plain)?.z;
                        let above = V3::new(home.x, home.y, tip.z.max(home.z));
                        self.travel(next, i, &[above, home], ctx)?;
                        self.touch_down(next, i, ctx)?;
                    }
                } else {
                    if (home - tip).norm() < 1e-3 {
                        return Err(plain(violation(
                            Constraint::Inapplicable,
                            format!("limb {limb} is already at its initial position"),
                        )));
                    }
                    self.travel(next, i, &[home], ctx)?;
                }
            }
            ModuleKind::Drive { sign } => {
                self.need(self.robot.equipment.wheels, "wheels")
                    .map_err(plain)?;
                let yaw = yaw_of(&state.body_rot);
                let delta = UnitQuaternion::from_axis_angle(&V3::z_axis(), yaw)
                    * V3::new(sign.factor() * inc.drive, 0.0, 0.0);
                self.move_whole(next, delta, UnitQuaternion::identity());
                self.checked_whole(next, state, ctx.memo)?;
            }
            ModuleKind::Turn { sign } => {
                self.need(self.robot.equipment.wheels, "wheels")
                    .map_err(plain)?;
                let r = UnitQuaternion::from_axis_angle(&V3::z_axis(), sign.factor() * inc.turn);
                self.move_whole(next, V3::zeros(), r);
                self.checked_whole(next, state, ctx.memo)?;
            }
            ModuleKind::Grasp | ModuleKind::Release => {
                self.need(self.robot.equipment.gripper, "a gripper")
                    .map_err(plain)?;
                let grasp = kind == ModuleKind::Grasp;
                if grasp == state.holding {
                    let what = if grasp {
                        "already holds an object"
                    } else {
                        "holds nothing"
                    };
                    return Err(plain(violation(
                        Constraint::Inapplicable,
                        format!("the gripper {what}"),
                    )));
                }
                next.holding = grasp;
            }
            ModuleKind::TransmitVideo | ModuleKind::EndVideo => {
                self.need(
                    self.robot.equipment.camera && self.robot.equipment.radio,
                    "a camera and a radio",
                )
                .map_err(plain)?;
                let start = kind == ModuleKind::TransmitVideo;
                if start == state.video_on {
                    let what = if start {
                        "already transmitting"
                    } else {
                        "not transmitting"
                    };
                    return Err(plain(violation(
                        Constraint::Inapplicable,
                        format!("video is {what}"),
                    )));
                }
                next.video_on = start;
                next.energy += en.video;
            }
            ModuleKind::LaserScan => {
                self.need(self.robot.equipment.laser, "a laser")
                    .map_err(plain)?;
                next.energy += en.laser_scan;
            }
            ModuleKind::Recharge => {
                self.need(self.robot.equipment.solar_arrays, "solar arrays")
                    .map_err(plain)?;
                next.energy -= en.recharge.min(next.energy);
            }
            ModuleKind::Communicate => {
                self.need(self.robot.equipment.radio, "a radio")
                    .map_err(plain)?;
                next.energy += en.communicate;
            }
            ModuleKind::Sleep => next.energy += en.sleep,
        }
        // Power, at the end of the module.
        if let Err(v) = self.power(next) {
            let f = next.figures;
            return Err((v, Some(Box::new((next.clone(), f)))));
        }
        (ctx.observe)(&Probe {
            phase: Phase::End,
            state: next,
            figures: next.figures,
            module: id,
            violated: false,
            path: None,
        });
        Ok(())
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

    /// Checks `next` (which moved by `scope` from `prev`) and adds the work of the motion.
    fn checked(
        &self,
        next: &mut State,
        scope: Scope,
        proof: Proof,
        prev: &Before,
        memo: &mut Memo,
    ) -> Result<(), Failed> {
        match self.check(next, scope, proof, memo) {
            Ok(()) => {
                next.energy += self.work(prev, next);
                Ok(())
            }
            Err((v, f)) => {
                let st = next.clone();
                Err((v, Some(Box::new((st, f)))))
            }
        }
    }

    /// Checks `next`, the whole robot moved from `state` on its wheels (no certificate covers
    /// it: every constraint is tested).
    fn checked_whole(
        &self,
        next: &mut State,
        state: &State,
        memo: &mut Memo,
    ) -> Result<(), Failed> {
        self.checked(next, Scope::All, Proof::Unknown, &Before::of(state), memo)
    }

    /// A standing foot unloads: the other legs hold the robot in the pose it had.
    fn lift_off(&self, next: &mut State, i: usize, ctx: &mut Ctx<'_, '_>) -> Result<(), Failed> {
        next.limbs[i].contact = false;
        let limb = self.robot.limbs[i].id;
        self.check(next, Scope::Support, Proof::Unknown, ctx.memo)
            .map_err(|(v, f)| {
                let v = Violation {
                    detail: format!("lifting limb {limb}: {}", v.detail),
                    ..v
                };
                (v, Some(Box::new((next.clone(), f))))
            })?;
        (ctx.observe)(&Probe {
            phase: Phase::Lift,
            state: next,
            figures: next.figures,
            module: ctx.id,
            violated: false,
            path: None,
        });
        Ok(())
    }

    /// A raised foot at the terrain (its sphere resting on a tread) is placed: the foothold must be
    /// its radius from the tread's edges; then it loads.
    fn touch_down(&self, next: &mut State, i: usize, ctx: &mut Ctx<'_, '_>) -> Result<(), Failed> {
        let normal = self
            .check_foothold(next, i)
            .map_err(|v| (v, Some(Box::new((next.clone(), next.figures)))))?
            .normal;
        (ctx.observe)(&Probe {
            phase: Phase::Place,
            state: next,
            figures: next.figures,
            module: ctx.id,
            violated: false,
            path: None,
        });
        let r = self.robot.limb_model.radius;
        let tip = next.limbs[i].tip;
        next.limbs[i].contact = true;
        next.limbs[i].foothold = foothold_of(&tip, &normal, r);
        next.limbs[i].normal = normal;
        self.check(next, Scope::Support, Proof::Unknown, ctx.memo)
            .map_err(|(v, f)| (v, Some(Box::new((next.clone(), f)))))
    }

    /// Whether standing foot (or foot about to stand) `i` may stand where it rests: at least
    /// its radius from every change of level, on a face friction holds, clear of creases (see
    /// [`Terrain::foothold_fault`]). Returns where it rests.
    fn check_foothold(&self, st: &State, i: usize) -> Result<crate::terrain::Rest, Violation> {
        let r = self.robot.limb_model.radius;
        let tip = st.limbs[i].tip;
        let rest = self.rest_at(i, tip.x, tip.y)?;
        match self
            .terrain
            .foothold_fault(&tip, &rest, r, self.cfg.friction, POSITION_EPS)
        {
            Some(why) => Err(violation(
                Constraint::TerrainInterference,
                format!("limb {} foot {why}", self.robot.limbs[i].id),
            )),
            None => Ok(rest),
        }
    }

    /// A standing foot steps to `to` (x, y; z becomes the terrain's): lift, swing over the
    /// highest terrain under its path, place, load.
    fn step_foot(
        &self,
        next: &mut State,
        i: usize,
        to: V3,
        ctx: &mut Ctx<'_, '_>,
    ) -> Result<(), Failed> {
        let r = self.robot.limb_model.radius;
        let a = next.limbs[i].tip;
        let ground = self.rest_at(i, to.x, to.y).map_err(|v| (v, None))?.z;
        let apex = (self.terrain.swing_top(&a, &to, r).unwrap_or(ground - r)
            + self.cfg.increments.swing_clearance
            + r)
            .max(a.z);
        self.lift_off(next, i, ctx)?;
        self.travel(
            next,
            i,
            &[
                V3::new(a.x, a.y, apex),
                V3::new(to.x, to.y, apex),
                V3::new(to.x, to.y, ground),
            ],
            ctx,
        )?;
        self.touch_down(next, i, ctx)
    }

    /// Moves the whole robot (wheels): every tip moves with the body, feet follow the terrain.
    fn move_whole(&self, next: &mut State, delta: V3, rot: UnitQuaternion<f64>) {
        let r = self.robot.limb_model.radius;
        let old_pos = next.body_pos;
        let old_rot = next.body_rot;
        next.body_pos = old_pos + delta;
        next.body_rot = rot * old_rot;
        for l in next.limbs.iter_mut() {
            let rel = l.tip - old_pos;
            l.tip = next.body_pos + rot * rel;
            if l.contact {
                // With no terrain under it the wheel keeps its height (the checks then judge it).
                if let Some(rest) = self.terrain.rest(l.tip.x, l.tip.y, r) {
                    l.tip.z = rest.z;
                    l.normal = rest.normal;
                }
                l.foothold = foothold_of(&l.tip, &l.normal, r);
            }
        }
    }

    /// The work of the motion from `a` to `b` (both checked): the larger of the joint work and
    /// the work against gravity.
    fn work(&self, a: &Before, b: &State) -> f64 {
        let mut joints = 0.0;
        let limbs = match a.only {
            Some(i) => &b.limbs[i..=i],
            None => &b.limbs[..],
        };
        for ((tau, q), lb) in a.joints.iter().zip(limbs) {
            for k in 0..3 {
                joints += (0.5 * (tau[k] + lb.tau[k]) * (lb.pose.q[k] - q[k])).abs();
            }
        }
        let rise = (b.com.z - a.com_z).max(0.0);
        joints.max(self.robot.mass() * self.cfg.gravity * rise)
    }

    /// Solves the limbs in `scope` and runs the checks of [`constraints`] in order (those
    /// `proof` leaves to test); on success the poses, torques, centre of mass and figures of
    /// `next` are current. On a violation, the figures known so far.
    fn check(
        &self,
        next: &mut State,
        scope: Scope,
        proof: Proof,
        memo: &mut Memo,
    ) -> Result<(), (Violation, Figures)> {
        let mut fig = Figures {
            body_clearance_m: next.figures.body_clearance_m,
            ..Figures::UNKNOWN
        };
        let at = |v: Violation, fig: Figures| (v, fig);
        // One rotation matrix for every check of the pose (the body does not move in them).
        let body = self.body_box(next);
        self.kinematic_limits(next, scope, &body)
            .map_err(|v| at(v, fig))?;
        match proof {
            Proof::Unknown => {
                self.terrain_interference(next, scope, &body, &mut fig)
                    .map_err(|v| at(v, fig))?;
                self.limb_interference(next, scope, &body)
                    .map_err(|v| at(v, fig))?;
            }
            Proof::Certified => self
                .body_interference(scope, &body, &mut fig)
                .map_err(|v| at(v, fig))?,
        }
        let mass = self
            .static_stability(next, &mut fig, memo)
            .map_err(|v| at(v, fig))?;
        self.actuator_saturation(next, mass, &mut fig, memo)
            .map_err(|v| at(v, fig))?;
        next.figures = fig;
        Ok(())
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

/// What the work of a motion needs of the pose it starts from: each limb's joint torques and
/// angles (or only those of the one limb that moves), and the centre of mass's height.
struct Before {
    joints: PerLimb<([f64; 3], [f64; 3])>,
    /// The one limb that moves, when only one does: the others' joints keep their angles (the
    /// same bits), so their terms of the work are zero and adding them changes nothing.
    only: Option<usize>,
    com_z: f64,
}

impl Before {
    fn of(s: &State) -> Before {
        Before {
            joints: PerLimb::of(&s.limbs, |l| (l.tau, l.pose.q)),
            only: None,
            com_z: s.com.z,
        }
    }

    /// Before a motion of limb `i` alone.
    fn of_limb(s: &State, i: usize) -> Before {
        Before {
            joints: PerLimb::of(&s.limbs[i..=i], |l| (l.tau, l.pose.q)),
            only: Some(i),
            com_z: s.com.z,
        }
    }
}

/// One value per limb, on the stack for up to [`INLINE_LIMBS`] limbs (on the heap past
/// them), built in place: it is made at every sub-step, where moving an inline vector out of a
/// builder costs a copy of it.
#[derive(Clone, Debug)]
pub(crate) enum PerLimb<T> {
    Inline([T; INLINE_LIMBS], usize),
    Heap(Vec<T>),
}

impl<T: Copy + Default> PerLimb<T> {
    /// `limbs.iter().map(f)`, kept.
    #[inline(always)]
    pub(crate) fn of(limbs: &[LimbState], f: impl Fn(&LimbState) -> T) -> PerLimb<T> {
        if limbs.len() > INLINE_LIMBS {
            return PerLimb::Heap(limbs.iter().map(f).collect());
        }
        let mut out = PerLimb::Inline([T::default(); INLINE_LIMBS], limbs.len());
        if let PerLimb::Inline(buf, _) = &mut out {
            for (b, l) in buf.iter_mut().zip(limbs) {
                *b = f(l);
            }
        }
        out
    }
}

impl<T> std::ops::Deref for PerLimb<T> {
    type Target = [T];
    fn deref(&self) -> &[T] {
        match self {
            PerLimb::Inline(buf, n) => &buf[..*n],
            PerLimb::Heap(v) => v,
        }
    }
}

/// A violation with the pose that violated it (and its figures so far), when there was one.
type Failed = (Violation, Option<Box<(State, Figures)>>);

/// What a module's phases report to.
struct Ctx<'a, 'o> {
    id: ModuleId,
    observe: &'a mut Observer<'o>,
    /// What the checks may reuse from one pose to the next (and from module to module).
    memo: &'a mut Memo,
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

/// The contact point of a foot sphere centred at `tip` resting on a face of normal `n`: `r`
/// against the normal (straight below on level ground, the same bits as `tip.z - r`).
fn foothold_of(tip: &V3, n: &V3, r: f64) -> V3 {
    if *n == V3::z() {
        V3::new(tip.x, tip.y, tip.z - r)
    } else {
        tip - n * r
    }
}

fn yaw_of(q: &UnitQuaternion<f64>) -> f64 {
    q.euler_angles().2
}
