//! The simulator's settings: module increments, tolerances, the energy model, the fitness
//! weights, the goal and the start pose. Scenario files carry them (see the coordinator).

use serde::{Deserialize, Serialize};

/// One inch, metres: the one conversion of the paper's inches (scenario and robot files are
/// written in SI units; the paper's figures are converted with this).
pub const INCH: f64 = 0.0254;

/// The fixed size of each module's motion.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Increments {
    /// Body translation per module (001-006), metres.
    pub body_translation: f64,
    /// Body rotation per module (011-016), radians.
    pub body_rotation: f64,
    /// Limb tip translation per module (N01-N06), metres.
    pub limb_translation: f64,
    /// How far above the highest terrain under its path a stepping foot swings, metres.
    pub swing_clearance: f64,
    /// Wheel drive per module (051, 052), metres.
    pub drive: f64,
    /// Wheel turn per module (055, 056), radians.
    pub turn: f64,
}

impl Default for Increments {
    fn default() -> Self {
        Increments {
            body_translation: INCH,
            body_rotation: 5f64.to_radians(),
            limb_translation: INCH,
            swing_clearance: 0.5 * INCH,
            drive: 2.0 * INCH,
            turn: 10f64.to_radians(),
        }
    }
}

/// Energy spent by modules, joules, and the budget.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnergyModel {
    /// The budget a plan may spend, joules.
    pub budget: f64,
    /// Electronics and control overhead of every module, joules.
    pub per_module: f64,
    pub laser_scan: f64,
    pub video: f64,
    pub communicate: f64,
    pub sleep: f64,
    /// Energy a recharge module gives back (never below zero spent), joules.
    pub recharge: f64,
}

impl Default for EnergyModel {
    fn default() -> Self {
        EnergyModel {
            budget: 2000.0,
            per_module: 0.2,
            laser_scan: 5.0,
            video: 2.0,
            communicate: 10.0,
            sleep: 0.05,
            recharge: 20.0,
        }
    }
}

/// The weights of f = a1 (D0 - D) - a2 P + a3 delta (see `fitness`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FitnessWeights {
    /// a1, per metre of progress.
    pub distance: f64,
    /// a2, per joule.
    pub power: f64,
    /// a3, for reaching the goal.
    pub goal: f64,
    /// Share of the feet in the robot's distance to the goal (0 = body only, 1 = feet only).
    pub feet_share: f64,
    /// Share of the farthest foot in the feet's distance (0 = their mean, 1 = the laggard only).
    pub laggard_share: f64,
}

impl Default for FitnessWeights {
    fn default() -> Self {
        FitnessWeights {
            distance: 100.0,
            power: 0.01,
            goal: 50.0,
            feet_share: 0.8,
            laggard_share: 0.75,
        }
    }
}

/// The body's pose at the start.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StartPose {
    /// x of the body's centre, metres.
    pub x: f64,
    /// y of the body's centre, metres.
    pub y: f64,
    /// Height of the body's centre above the terrain under it, metres.
    pub height: f64,
    /// Body pitch, radians (REP 103: positive is nose down).
    pub pitch: f64,
    /// Body yaw, radians (REP 103: positive turns x toward y).
    pub yaw: f64,
}

impl Default for StartPose {
    fn default() -> Self {
        StartPose {
            x: 0.0,
            y: 0.0,
            height: 6.0 * INCH,
            pitch: 0.0,
            yaw: 0.0,
        }
    }
}

/// Where the feet must stand for the goal to hold (besides the body's line `goal_x`).
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FeetGoal {
    /// Every leg's contact point at x >= this line, metres.
    pub past_x: Option<f64>,
    /// Every leg's foot on the top tread (the tread of the last step), at least the foot's
    /// radius from its edges; on a terrain with boxes or a map, every foot at the height of the
    /// terrain under the goal (within 5 mm).
    pub on_top_tread: bool,
}

/// A goal region in the plane: a disk every leg's foot must stand in, with the body's centre
/// over it (`[task] goal = { x, y, radius }`), metres.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalDisk {
    pub x: f64,
    pub y: f64,
    pub radius: f64,
}

/// Everything the simulator needs besides the robot and the terrain.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SimConfig {
    pub increments: Increments,
    pub energy: EnergyModel,
    pub fitness: FitnessWeights,
    pub start: StartPose,
    /// The goal: the body's centre at x >= goal_x with every leg standing, stable, and the feet
    /// where `feet_goal` says.
    pub goal_x: f64,
    /// A goal region in the plane in place of the line `goal_x` (which is then its centre's x):
    /// distances are measured in 3D rather than in the x-z plane.
    pub goal_disk: Option<GoalDisk>,
    pub feet_goal: FeetGoal,
    /// Least distance between the body and the terrain, metres.
    pub body_clearance: f64,
    /// Least distance between a limb segment's capsule and the terrain, metres: a thigh whole, a
    /// shank from its knee to `radius + limb_clearance` short of its tip (the foot, which rests on
    /// the terrain, and what is next to it). 0 lets them touch (within `contact_tolerance`).
    pub limb_clearance: f64,
    /// Coefficient of friction at the feet (the cone that contact forces must stay inside).
    pub friction: f64,
    /// Required distance of the centre of mass inside the support polygon, metres.
    pub stability_margin: f64,
    /// How far a shape may touch into the terrain without counting as interference, metres.
    pub contact_tolerance: f64,
    /// Gravitational acceleration, m/s^2.
    pub gravity: f64,
}

impl SimConfig {
    /// Settings with every default and this goal.
    pub fn with_goal(goal_x: f64) -> SimConfig {
        SimConfig {
            increments: Increments::default(),
            energy: EnergyModel::default(),
            fitness: FitnessWeights::default(),
            start: StartPose::default(),
            goal_x,
            goal_disk: None,
            feet_goal: FeetGoal::default(),
            body_clearance: 0.005,
            limb_clearance: 0.0,
            friction: 0.5,
            stability_margin: 0.005,
            contact_tolerance: 0.001,
            gravity: 9.81,
        }
    }
}
