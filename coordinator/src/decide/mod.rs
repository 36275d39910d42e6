//! Pure decisions, as functions of state and events: the filter hierarchy, the run tracker
//! (the deterministic stop), the supervision state machines and the progress events. No clock,
//! no I/O: time arrives in the events, so every decision can be replayed in a unit test.

pub mod filters;
pub mod progress;
pub mod supervise;
pub mod tracker;
