//! Shared types of selfplan: action-module ids, the paper's Table 1 inventory, plans and evaluation
//! results. Every other crate speaks in these types; this crate does no I/O.

pub mod eval;
pub mod inventory;
pub mod ipc;
pub mod module;
pub mod net;
pub mod wire;

pub use eval::{Constraint, Evaluation, Stop};
pub use inventory::{
    FIRST_MACRO_ID, Inventory, Macro, MacroError, ModuleSpec, Need, TaskKind, Uses,
};
pub use module::{Axis, ModuleId, ModuleKind, Plan, Sign};
pub use wire::{
    MessageKind, PROTOCOL_VERSION, PlanHeader, PlanRules, Refusal, check_plan, plan_hash,
};
