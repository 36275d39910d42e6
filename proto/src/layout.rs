//! What every process of a run agrees on: the [`Layout`] the coordinator writes into each spec,
//! the run id that stands for the run's name in every message, and whose wake-up event is whose.
//! Pure data; the iceoryx2 services are opened from it in `services` (feature `ipc`).

use serde::{Deserialize, Serialize};

/// Migrations a sender may run ahead of a receiver before its migrants are dropped (counted).
pub const MIGRATION_LEAD: usize = 64;

/// What every process of a run agrees on; the coordinator writes it into each spec.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Layout {
    /// The run's name, part of every service name.
    pub run: String,
    /// [`run_id`] of `run`, carried in every message.
    pub run_id: u64,
    pub islands: u32,
    /// Worker slots; a restarted worker takes its predecessor's slot.
    pub workers: u32,
    /// The most plans an island evaluates in one generation (its population).
    pub batch: u32,
    /// The longest plan (GA `max_length`).
    pub max_len: u32,
    /// Migrants an island sends each neighbour per migration.
    pub migrants: u32,
}

/// The u64 that stands for a run name in messages (FNV-1a of its bytes).
pub fn run_id(run: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in run.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// Whose wake-up event.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wake {
    Island(u32),
    Worker(u32),
    Coordinator,
}
