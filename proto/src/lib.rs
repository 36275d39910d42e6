//! Shared types of selfplan: action-module ids, the paper's Table 1 inventory, plans and
//! evaluation results, and everything that crosses a process boundary: the run's [`Layout`],
//! the wire formats (`wire`), the exit codes ([`Exit`]).
//!
//! Pure by default. The `ipc` feature adds the transport of one host: the iceoryx2 services
//! (`services`).

pub mod eval;
pub mod exit;
pub mod inventory;
pub mod layout;
pub mod module;
pub mod wire;

#[cfg(feature = "ipc")]
pub mod services;

pub use eval::{Constraint, Evaluation, Stop};
pub use exit::Exit;
pub use inventory::{
    FIRST_MACRO_ID, Inventory, Macro, MacroError, ModuleSpec, Need, TaskKind, Uses,
};
pub use layout::{Layout, MIGRATION_LEAD, Wake, run_id};
pub use module::{Axis, ModuleId, ModuleKind, Plan, Sign};
pub use wire::{
    MessageKind, PROTOCOL_VERSION, PlanHeader, PlanRules, Refusal, check_plan, plan_hash,
    plan_hash_ids,
};
