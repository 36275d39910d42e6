//! What an evaluation of a plan returns: fitness, how far it got, and which constraint stopped it.

use crate::module::ModuleId;
use serde::{Deserialize, Serialize};
use std::fmt;

/// The constraints the simulator checks after every module, in the order it checks them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Constraint {
    /// The module cannot apply in the state it meets (lowering a foot that already stands, a
    /// module whose limb or equipment the robot lacks, a grasp while already holding ...).
    Inapplicable,
    /// A foot out of reach or a joint past its limit.
    KinematicLimit,
    /// A body or limb shape penetrates the terrain.
    TerrainInterference,
    /// Limbs colliding with each other or with the body.
    LimbInterference,
    /// The centre of mass is not inside the support polygon with the required margin.
    StaticStability,
    /// A joint torque beyond its limit.
    ActuatorSaturation,
    /// Energy spent beyond the budget.
    Power,
}

impl Constraint {
    /// Every constraint, in checking order.
    pub const ALL: [Constraint; 7] = [
        Constraint::Inapplicable,
        Constraint::KinematicLimit,
        Constraint::TerrainInterference,
        Constraint::LimbInterference,
        Constraint::StaticStability,
        Constraint::ActuatorSaturation,
        Constraint::Power,
    ];

    /// The snake-case name used in files and logs.
    pub const fn name(self) -> &'static str {
        match self {
            Constraint::Inapplicable => "inapplicable",
            Constraint::KinematicLimit => "kinematic_limit",
            Constraint::TerrainInterference => "terrain_interference",
            Constraint::LimbInterference => "limb_interference",
            Constraint::StaticStability => "static_stability",
            Constraint::ActuatorSaturation => "actuator_saturation",
            Constraint::Power => "power",
        }
    }
}

impl fmt::Display for Constraint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Where and why a simulation stopped before the goal.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Stop {
    pub constraint: Constraint,
    /// 0-based index of the offending module in the plan.
    pub module_index: u32,
    pub module: ModuleId,
    /// A human-readable account (which limb, which joint, by how much).
    pub detail: String,
}

/// The result of simulating one plan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    pub fitness: f64,
    /// Modules executed without violation (the successful prefix).
    pub executed: u32,
    pub reached: bool,
    /// Energy spent by the executed prefix, joules.
    pub energy: f64,
    /// Distance to the goal after the executed prefix, metres.
    pub distance: f64,
    /// Why the simulation stopped; `None` when the goal was reached or the plan ran out.
    pub stop: Option<Stop>,
}

impl Evaluation {
    /// Whether two evaluations of a plan are the same, bit for bit: fitness, energy and
    /// distance by their bits, the executed count, the goal, and where the plan stopped
    /// (constraint, module index, module). The one rule every check of a received or resumed
    /// evaluation uses (migrants, best plans, the final plan, incremental evaluation); the
    /// stop's wording is not compared (it is not carried between processes).
    pub fn same_bits(&self, other: &Evaluation) -> bool {
        self.same_bits_after(other, 0)
    }

    /// Whether `self`, a plan run from the start, is `rest`, what follows its first `k` modules
    /// run from where they leave the robot (whose executed count and stop index are counted
    /// from the end of the prefix), bit for bit as [`Evaluation::same_bits`] says.
    pub fn same_bits_after(&self, rest: &Evaluation, k: usize) -> bool {
        let stop = |s: &Option<Stop>, k: u64| {
            s.as_ref()
                .map(|s| (s.constraint, u64::from(s.module_index) + k, s.module))
        };
        self.same_end(rest)
            && u64::from(self.executed) == u64::from(rest.executed) + k as u64
            && stop(&self.stop, 0) == stop(&rest.stop, k as u64)
    }

    /// Whether two runs ended in the same place, bit for bit: fitness, energy and distance by
    /// their bits, and the goal; not how many modules (or which gene) got them there. What a plan
    /// with macros and the same plan spelled out as their modules share.
    pub fn same_end(&self, other: &Evaluation) -> bool {
        self.fitness.to_bits() == other.fitness.to_bits()
            && self.reached == other.reached
            && self.energy.to_bits() == other.energy.to_bits()
            && self.distance.to_bits() == other.distance.to_bits()
    }

    /// Modules the simulation applied: the executed ones and the one that stopped the plan. The
    /// measure of simulation work.
    pub fn modules_simulated(&self) -> u64 {
        u64::from(self.executed) + u64::from(self.stop.is_some())
    }
}
