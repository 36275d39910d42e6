//! Supervision as pure state machines: what the coordinator's run loop and an agent decide, as
//! functions of (state, event) -> orders. The processes feed them what they see (a report, a
//! best plan, a process exit, a host lost or back, a tick with the time elapsed) and carry out
//! the orders they return (stop at a generation, stop now, restart a worker, give up a host,
//! shut down, a log line). No clock, no I/O: time arrives in the events, so every sequence of
//! events can be replayed in a unit test.
//!
//! One file per state machine: [`run::RunSupervisor`] (the coordinator's run loop),
//! [`agent::AgentSupervisor`] (another host's agent), [`workers::WorkerWatch`] (one host's
//! sim-worker slots) and [`admission::Admission`] (what a bridge lets in from other hosts);
//! here, what they share: the orders they give and how a child process ended.

pub mod admission;
pub mod agent;
pub mod run;
#[cfg(test)]
mod tests;
pub mod workers;

pub use admission::{Admission, Refused, Side};
pub use agent::{AgentEvent, AgentSupervisor};
pub use run::{Deadlines, Hosts, RunEvent, RunFigures, RunSupervisor};
pub use workers::WorkerWatch;

use selfplan_proto::wire::{Control, ControlKind};

/// Worker restarts over a run (per host) before a dead slot stays dead.
pub const MAX_RESTARTS: u32 = 200;
/// Seconds islands get to finish once the run is stopped.
pub const STOP_TIMEOUT_S: f64 = 30.0;
/// Seconds a started worker gets to report ready before it is taken for hung.
pub const WORKER_START_S: f64 = 60.0;
/// A worker that dies within this many seconds of its start died quickly: its next restart
/// waits (0.1 s, doubled for every further quick death, at most [`MAX_BACKOFF_S`]).
pub const QUICK_DEATH_S: f64 = 3.0;
pub const MAX_BACKOFF_S: f64 = 10.0;
/// Seconds between the notes that the run waits for a silent island.
pub const SILENT_NOTE_S: f64 = 10.0;

/// How a child process ended, as the operator should read it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ExitHow {
    pub code: Option<i32>,
    pub signal: Option<i32>,
}

impl ExitHow {
    /// It refused its input (exit 2): starting it again would fail again.
    pub fn bad_input(&self) -> bool {
        self.code == Some(i32::from(selfplan_proto::Exit::BadInput.code()))
    }
}

impl std::fmt::Display for ExitHow {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match (self.code, self.signal) {
            (Some(2), _) => write!(f, "exit code 2: bad input, see its error above"),
            (Some(c), _) => write!(f, "exit code {c}"),
            (_, Some(7)) => write!(
                f,
                "signal 7, SIGBUS: out of shared memory (is /dev/shm full?)"
            ),
            (_, Some(9)) => write!(f, "signal 9, SIGKILL"),
            (_, Some(6)) => write!(f, "signal 6, SIGABRT"),
            (_, Some(11)) => write!(f, "signal 11, SIGSEGV"),
            (_, Some(s)) => write!(f, "signal {s}"),
            (None, None) => write!(f, "unknown status"),
        }
    }
}

/// What a supervisor orders; the loop that feeds it carries them out in order.
#[derive(Debug, Clone, PartialEq)]
pub enum Order {
    /// Every island: evolve up to this generation, then finish (deterministic stop).
    StopAt(u64),
    /// Every island: finish now.
    StopNow,
    /// Every island: island `i` is gone, do not wait for its migrants.
    IslandLost(u32),
    /// This host's islands: worker slot `w` died, resend what it held; `true` if the plan it
    /// was on is to blame (a lost attempt towards quarantine).
    WorkerLost(u32, bool),
    /// This host's islands: worker slot `w` is ready again.
    WorkerUp(u32),
    /// Start worker slot `w` again.
    RestartWorker(u32),
    /// Kill worker slot `w` (hung); its exit restarts it.
    KillWorker(u32),
    /// Kill island `i` (silent past `--island-deadline`, given up as lost).
    KillIsland(u32),
    /// Host `h` is given up (its islands are lost).
    GiveUpHost(u32),
    /// Tell the coordinator about this host's workers (agents).
    Health {
        workers_restarted: u32,
        workers_down: u32,
        note: String,
    },
    /// Tell the coordinator an island of this host ended (agents).
    Exited {
        island: u32,
        clean: bool,
        how: String,
    },
    /// Stop every process and leave the loop, for this reason.
    ShutDown(String),
    /// A line for the operator.
    Log(String),
}

impl Order {
    /// The control message this order sends to the run's processes, if it is one.
    pub fn control(&self, run: u64) -> Option<Control> {
        let (kind, target, value) = match *self {
            Order::StopAt(g) => (ControlKind::StopAt, 0, g),
            Order::StopNow => (ControlKind::StopNow, 0, 0),
            Order::IslandLost(i) => (ControlKind::IslandLost, i, 0),
            Order::WorkerLost(w, blame) => (ControlKind::WorkerLost, w, u64::from(blame)),
            Order::WorkerUp(w) => (ControlKind::WorkerUp, w, 0),
            _ => return None,
        };
        Some(Control::new(run, kind, target, value))
    }
}
