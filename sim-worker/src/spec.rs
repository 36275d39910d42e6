//! What the coordinator hands a sim-worker process: the run's layout and everything the
//! simulator is built from (robot, simulation settings, terrain). Plain data, written by the
//! coordinator as postcard and read once at start; evaluation is then a pure function of
//! (this spec, plan), so a plan retried on another worker gets the same answer.

use crate::{RobotModel, SimConfig, SimError, Simulator, TerrainSpec};
use selfplan_proto::{Inventory, Layout, PlanRules};
use serde::{Deserialize, Serialize};

/// One sim-worker process's orders.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WorkerSpec {
    pub layout: Layout,
    /// What a plan request must satisfy (run, islands, reduced inventory, length bounds): the
    /// same check as every other received plan.
    pub rules: PlanRules,
    /// What the simulator is built from.
    pub recipe: SimRecipe,
    /// Fault injection for tests of the fault handling: the worker aborts (as a crash would)
    /// on any plan whose hash is a multiple of this. Never set in a real run.
    pub crash_modulo: Option<u64>,
    /// Whether and how plans resume from kept states (`--full-simulation`, `--check-incremental`).
    pub incremental: crate::IncrementalSpec,
    /// The coordinator's process id: the worker exits when its parent is no longer this.
    pub parent: u32,
}

impl WorkerSpec {
    /// The simulator this spec describes.
    pub fn simulator(&self) -> Result<Simulator, SimError> {
        self.recipe.build()
    }
}

/// Everything a run's simulator is built from, the one recipe: the coordinator's own
/// simulator, every sim-worker's and every island's (which checks migrants) come from it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SimRecipe {
    pub robot: RobotModel,
    pub sim: SimConfig,
    pub terrain: TerrainSpec,
    /// Macro modules of the run's augmented inventory (checked by the coordinator).
    pub macros: Vec<selfplan_proto::Macro>,
    /// Modules the robot has executed already (`selfplan replan`): plans run from the state
    /// they leave it in ([`Simulator::started_after`]). Empty for a search from the start.
    pub prefix: Vec<selfplan_proto::ModuleId>,
    /// Where the robot stands, as measured (`plan --start-state`), in place of the scenario's
    /// start pose ([`Simulator::started_from`]); the prefix, if any, runs from there.
    pub start: Option<crate::StartState>,
}

impl SimRecipe {
    /// The simulator on the paper's inventory and the run's macros, with the robot where the
    /// executed prefix leaves it.
    pub fn build(&self) -> Result<Simulator, SimError> {
        let inv = Inventory::with_macros(&self.macros).map_err(SimError::Macro)?;
        let sim = Simulator::with_terrain(self.robot.clone(), self.sim, &self.terrain, &inv)?;
        let sim = match &self.start {
            Some(s) => sim.started_from(s)?,
            None => sim,
        };
        sim.started_after(&self.prefix)
    }

    /// The same recipe from the start (no executed prefix; a measured start stays).
    pub fn from_start(&self) -> SimRecipe {
        SimRecipe {
            prefix: Vec::new(),
            ..self.clone()
        }
    }
}
