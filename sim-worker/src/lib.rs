//! selfplan's quasi-static simulator: the robot model, the terrain and the constraint checks that
//! give a plan its fitness. Pure: no I/O, no clock; the same inputs give the same bits.
//!
//! The sim-worker process (module `process`, feature `process`) wraps [`Simulator::evaluate`]
//! in iceoryx2; [`WorkerSpec`] is what it is built from.

pub mod angle;
pub mod config;
pub mod geometry;
pub mod incremental;
pub mod kinematics;
pub mod lp;
#[cfg(feature = "process")]
pub mod process;
pub mod robot;
pub mod sim;
pub mod spec;
pub mod support;
pub mod terrain;

pub use config::INCH;
pub use config::{
    EnergyModel, FeetGoal, FitnessWeights, GoalDisk, Increments, SimConfig, StartPose,
};
pub use incremental::{
    Evaluator, IncrementalSpec, Kept, Mismatch, StateStore, StoreStats, evaluate_kept, same_bits,
};
pub use robot::{
    Ankle, BodyModel, Equipment, JointModel, LimbModel, LimbMount, LimbRole, RobotModel,
};
pub use sim::{
    Figures, Outcome, Phase, Probe, Resume, SimError, Simulator, StartState, State, Violation,
};
pub use spec::{SimRecipe, WorkerSpec};
pub use terrain::{BoxSpec, GridSpec, Step, Terrain, TerrainSpec, Tread};
