//! What the coordinator hands an island process: the run's layout, the search settings (with the
//! reduced inventory the island and its mutation draw from), the mode and the fault-handling
//! bounds. Plain data, written by the coordinator as postcard and read once at start.

use crate::migration::MigrationPolicy;
use crate::params::{GaParams, StopRules};
use selfplan_proto::Layout;
use selfplan_proto::ModuleId;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Settings of a search.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SearchSpec {
    pub seed: u64,
    pub islands: u32,
    pub ga: GaParams,
    pub stop: StopRules,
    pub migration: MigrationPolicy,
    pub genes: Vec<ModuleId>,
    /// Plans that seed every island's first population beside random ones, with mutants of
    /// them ([`Island::warm_start`]): the old plan's remaining modules when re-planning.
    pub warm: Vec<selfplan_proto::Plan>,
    /// Each island's strategy, cycled when shorter ([`crate::strategy_of`]; empty: the GA).
    pub strategies: Vec<crate::Strategy>,
}

impl SearchSpec {
    /// Island `id` as the search starts it: of its strategy, warm-started. The one place an
    /// island of a run is made, in process and on processes.
    pub fn fresh_island(&self, id: u32) -> Result<crate::Island, crate::GaError> {
        let strategy = crate::strategy_of(&self.strategies, id);
        let mut island =
            crate::Island::new_with(id, self.seed, self.ga, self.genes.clone(), strategy)?;
        island.warm_start(self.seed, &self.warm);
        Ok(island)
    }
}

/// One island process's orders.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct IslandSpec {
    pub layout: Layout,
    pub search: SearchSpec,
    /// Migration at generation barriers (same seed, same bits) or asynchronous.
    pub deterministic: bool,
    /// A worker that holds plans and is silent this long is hung (milliseconds).
    pub worker_deadline_ms: u64,
    /// Lost attempts after which a plan is quarantined with the worst fitness.
    pub max_tries: u32,
    /// Where the island writes `island-<n>.jsonl` (migrations, progress, worker faults).
    pub log_dir: Option<PathBuf>,
    /// The coordinator's process id: the island exits when its parent is no longer this.
    pub parent: u32,
    /// Save the island's state every this many generations (into `state_dir`, as
    /// `island-<n>-<generation>.state`), for the coordinator's checkpoint.
    pub checkpoint_every: Option<u64>,
    /// Start from the state in `state_dir/island-<n>.resume` (a checkpoint's), not afresh.
    pub resume: bool,
    /// The run's private directory (set by the coordinator when it writes the spec).
    pub state_dir: Option<PathBuf>,
}

/// The file island `id`'s state after generation `g` is saved in.
pub fn saved_state_file(dir: &std::path::Path, id: u32, g: u64) -> PathBuf {
    dir.join(format!("island-{id}-{g}.state"))
}

/// The file island `id` resumes from.
pub fn resume_file(dir: &std::path::Path, id: u32) -> PathBuf {
    dir.join(format!("island-{id}.resume"))
}

impl IslandSpec {
    /// What a plan received for this run must satisfy: its run, the reduced inventory, the GA's
    /// length bounds.
    pub fn plan_rules(&self) -> selfplan_proto::PlanRules {
        selfplan_proto::PlanRules::new(
            self.layout.run_id,
            self.layout.islands,
            self.search.genes.clone(),
            self.search.ga.min_length,
            self.search.ga.max_length,
        )
    }
}
