//! selfplan's genetic algorithm: populations of plans (chromosomes of module ids), tournament
//! selection, single-point crossover with an independent cut in each parent, mutation to a
//! module of the reduced inventory, elitism and the stopping rules. Pure: no I/O, no clock;
//! whoever holds the simulator evaluates the batches.
//!
//! The island process (module `process`, feature `process`) wires an [`Island`], its
//! [`Dispatch`] and [`Arrivals`] to iceoryx2.

pub mod dispatch;
pub mod exchange;
pub mod island;
pub mod migration;
pub mod ops;
pub mod params;
pub mod patterns;
#[cfg(feature = "process")]
pub mod process;
pub mod rng;
pub mod search;
pub mod spec;

pub use dispatch::{Assignment, Dispatch, Verdict, WorkerStatus, quarantine_evaluation};
pub use exchange::{Arrivals, MigrantRefusal};
pub use island::{Improvement, Island, Member, best_of, improvement_size};
pub use migration::{Delivery, MigrationError, MigrationPolicy, Topology, migrate};
pub use ops::{
    Crossed, LengthBounds, crossover, delete_gene, draw_site, insert_gene, mutate, random_plan,
    tournament,
};
pub use params::{GaError, GaParams, StopReason, StopRules, StopState};
pub use patterns::{Pattern, Ranked, rank_patterns, repeated_patterns};
pub use rng::{Purpose, derive_rng};
pub use search::{
    BatchEvaluator, Control, Progress, SearchResult, SearchSpec, Start, best_island, fresh_islands,
    run_search, run_search_from,
};
pub use spec::IslandSpec;
