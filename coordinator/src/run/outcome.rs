//! What a search found ([`Outcome`]) and the figures that go with it into the plan file: the
//! faults and migration counts of a run on processes ([`Faults`], [`NetFaults`]) and what
//! incremental evaluation did ([`IncrementalFigures`]). Plain data, filled by the in-process
//! search or by the coordinator from its supervisor's figures.

use selfplan_island::{Member, StopReason};
use serde::Serialize;
use std::time::Instant;

/// What either kind of search found.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub islands: u32,
    /// Best fitness over all islands after each generation (index 0: generation 1).
    pub history: Vec<f64>,
    /// Every improvement of an island's best plan: (island, generation, old, new).
    pub improvements: Vec<(u32, u64, Option<Member>, Member)>,
    /// (generation, evaluations) when a plan first reached the goal.
    pub first_success: Option<(u64, u64)>,
    pub best: Option<Member>,
    pub best_island: Option<u32>,
    pub reason: StopReason,
    pub generations: u64,
    pub evaluations: u64,
    pub simulations: u64,
    pub modules: u64,
    pub mode: String,
    pub workers: u32,
    pub run: Option<String>,
    pub faults: Option<Faults>,
    pub incremental: IncrementalFigures,
    /// When the first generation completed and when the stop was decided.
    pub first_generation: Option<Instant>,
    pub decided: Option<Instant>,
}

/// What incremental evaluation did in a run (see ARCHITECTURE.md, "Incremental evaluation").
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct IncrementalFigures {
    /// Whether plans resumed from kept states (`false` with `--full-simulation`).
    pub enabled: bool,
    /// Modules the simulator applied (a macro counts its constituents); `modules_simulated`
    /// counts every plan's modules as if simulated from the start. Depends on which worker got
    /// which plan, so unlike `modules_simulated` it may differ between runs of a seed.
    pub modules_applied: u64,
    /// Plans that resumed from a kept state.
    pub plans_resumed: u64,
    /// The most bytes one process's state store held (as last reported).
    pub store_bytes_max: u64,
    /// The bound of one process's store, bytes.
    pub store_bound: u64,
}

/// Counters of a run of island processes, summed over islands.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Faults {
    pub workers_restarted: u32,
    pub islands_lost: Vec<u32>,
    pub plans_retried: u64,
    pub plans_quarantined: u64,
    pub late_results: u64,
    pub undelivered: u64,
    pub migrants_sent: u64,
    pub migrants_accepted: u64,
    pub migrants_refused: u64,
    /// Hosts given up after being unreachable past the run file's grace (multi-host runs).
    pub hosts_lost: Vec<String>,
    /// The coordinator's side of the network (multi-host runs).
    pub network: Option<NetFaults>,
}

/// What the coordinator's host received from the network.
#[derive(Debug, Clone, Default, Serialize)]
pub struct NetFaults {
    /// Messages received on its stream.
    pub received: u64,
    /// Refused: malformed, another protocol version or run, plans that fail their checks.
    pub refused: u64,
    /// Messages put again for hosts that came back.
    pub resent: u64,
    /// Repeats dropped after reconnections (each message is handed on once).
    pub duplicates: u64,
}
