//! selfplan's genetic algorithm: populations of plans (chromosomes of module ids), tournament
//! selection, single-point crossover with an independent cut in each parent, mutation to a
//! module of the reduced inventory, elitism and the stopping rules. Pure: no I/O, no clock;
//! whoever holds the simulator evaluates the batches.
//!
//! One island of a run is an [`IslandNode`], a pure state machine owning an [`Island`], its
//! [`Dispatch`] and [`Arrivals`]: the island process (module `process`, feature `process`)
//! wires a node to iceoryx2, and the in-process search ([`run_search_from`]) drives the same
//! nodes over an in-memory exchange.

pub mod dispatch;
pub mod exchange;
pub mod island;
pub mod migration;
pub mod node;
pub mod ops;
pub mod params;
pub mod patterns;
#[cfg(feature = "process")]
pub mod process;
pub mod rng;
pub mod search;
pub mod spec;
pub mod strategy;

pub use dispatch::{Assignment, Dispatch, Verdict, WorkerStatus, quarantine_evaluation};
pub use exchange::{Arrivals, MigrantRefusal};
pub use island::{Improvement, Island, Member, best_of, improvement_size};
pub use migration::{Delivery, MigrationError, MigrationPolicy, Topology, migrate};
pub use node::{Action, Event, IslandNode, Note, Phase};
pub use ops::{
    Crossed, LengthBounds, crossover, delete_gene, draw_site, insert_gene, mutate, random_plan,
    tournament,
};
pub use params::{GaError, GaParams, StopReason, StopRules, StopState};
pub use patterns::{Pattern, Ranked, rank_patterns, repeated_patterns};
pub use rng::{Purpose, derive_rng};
pub use search::{
    BatchEvaluator, Control, Progress, Saving, SearchResult, SearchSpec, Start, best_island,
    best_island_of, fresh_islands, run_search, run_search_from,
};
pub use spec::IslandSpec;
pub use strategy::{Gait, Strategy, climb_child, gait_child, gait_plan, strategy_of};
