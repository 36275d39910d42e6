//! [`WorkerWatch`]: one host's sim-worker slots, as a state machine of (state, event) -> orders.

use super::{ExitHow, MAX_BACKOFF_S, Order, QUICK_DEATH_S, WORKER_START_S};

/// One host's sim-worker slots: which run, which are hung (silent past the deadline), which
/// wait for a restart (with back-off) or for their first report, which stay down.
#[derive(Debug, Clone)]
pub struct WorkerWatch {
    max_restarts: u32,
    restarts: u32,
    /// Seconds of silence after which a running worker is hung.
    deadline: f64,
    slots: Vec<Slot>,
    /// Whether a tick has come (the first dates every slot: time before it was start-up).
    ticked: bool,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum SlotState {
    /// Started (or restarted) at this time, not ready yet.
    Starting(f64),
    /// Ready; last heard of at this time.
    Running(f64),
    /// Told to die (hung); waiting for its exit.
    Killing,
    /// Dead; restarted at this time.
    Waiting(f64),
    /// Dead for good (bad input, or no restarts left).
    Down,
}

#[derive(Debug, Clone, Copy)]
struct Slot {
    state: SlotState,
    /// When it was last started.
    started: f64,
    /// Deaths soon after a start, in a row.
    quick_deaths: u32,
    /// Restarted and not yet announced ready (the islands were told it is lost).
    restarted: bool,
    /// It said it is alive (or ready) since the last tick: the tick dates it.
    heard: bool,
}

impl WorkerWatch {
    /// `workers` slots, all running (ready) at time 0; one silent `deadline` seconds is hung.
    pub fn new(workers: u32, max_restarts: u32, deadline: f64) -> WorkerWatch {
        WorkerWatch {
            max_restarts,
            restarts: 0,
            deadline,
            slots: vec![
                Slot {
                    state: SlotState::Running(0.0),
                    started: 0.0,
                    quick_deaths: 0,
                    restarted: false,
                    heard: false,
                };
                workers as usize
            ],
            ticked: false,
        }
    }

    /// Worker `w` ended at `now`: its plans go to the others ([`Order::WorkerLost`]); it is
    /// restarted while restarts last, at once or after a back-off if it died soon after its
    /// start, and never when it refused its input. Returns the orders and what to log.
    pub(super) fn exited(&mut self, w: u32, how: ExitHow, now: f64) -> (Vec<Order>, String) {
        let can_restart = self.restarts < self.max_restarts;
        let Some(slot) = self.slots.get_mut(w as usize) else {
            return (
                vec![Order::WorkerLost(w, false)],
                format!("an unknown sim-worker {w} ended ({how})"),
            );
        };
        // The plan it was on is to blame if it died of itself (a crash, an exit) or hung (we
        // killed it); not if someone else killed it (an operator, the OOM killer): then its
        // plans are innocent and go again without a strike.
        let killed_by_others = how.signal == Some(9) && slot.state != SlotState::Killing;
        let mut orders = vec![Order::WorkerLost(w, !killed_by_others)];
        if how.bad_input() {
            slot.state = SlotState::Down;
            return (
                orders,
                format!("sim-worker {w} ended ({how}); it is not restarted"),
            );
        }
        if !can_restart {
            slot.state = SlotState::Down;
            return (
                orders,
                format!(
                    "sim-worker {w} ended ({how}); {} restarts used, it stays down",
                    self.max_restarts
                ),
            );
        }
        self.restarts += 1;
        slot.restarted = true;
        if now - slot.started < QUICK_DEATH_S {
            slot.quick_deaths += 1;
        } else {
            slot.quick_deaths = 0;
        }
        let wait = if slot.quick_deaths <= 1 {
            0.0
        } else {
            (0.1 * 2f64.powi(i32::try_from(slot.quick_deaths - 2).unwrap_or(30))).min(MAX_BACKOFF_S)
        };
        let msg = if wait > 0.0 {
            slot.state = SlotState::Waiting(now + wait);
            format!(
                "sim-worker {w} ended ({how}) {} times soon after starting; its plans go to the others; restarting it in {wait:.1} s",
                slot.quick_deaths
            )
        } else {
            slot.state = SlotState::Starting(now);
            slot.started = now;
            orders.push(Order::RestartWorker(w));
            format!("sim-worker {w} ended ({how}); its plans go to the others; restarting it")
        };
        (orders, msg)
    }

    /// Worker `w` reported ready: true if it was restarted (the islands may use it again).
    pub(super) fn ready(&mut self, w: u32, now: f64) -> bool {
        let Some(slot) = self.slots.get_mut(w as usize) else {
            return false;
        };
        if matches!(slot.state, SlotState::Starting(_)) {
            slot.state = SlotState::Running(now);
        }
        slot.heard = true;
        std::mem::take(&mut slot.restarted)
    }

    /// Worker `w` said it is alive; the next tick dates it (events between ticks carry the
    /// previous tick's time).
    pub(super) fn alive(&mut self, w: u32) {
        if let Some(slot) = self.slots.get_mut(w as usize) {
            slot.heard = true;
        }
    }

    /// Restarts whose back-off is over, and workers silent past the deadline (killed; their
    /// exit restarts them).
    pub(super) fn tick(&mut self, now: f64) -> Vec<Order> {
        let mut orders = Vec::new();
        let first = !std::mem::replace(&mut self.ticked, true);
        for (w, slot) in self.slots.iter_mut().enumerate() {
            let w = u32::try_from(w).unwrap_or(u32::MAX);
            if let SlotState::Running(t) = &mut slot.state
                && (first || std::mem::take(&mut slot.heard))
            {
                *t = now;
            }
            match slot.state {
                SlotState::Waiting(at) if now >= at => {
                    slot.state = SlotState::Starting(now);
                    slot.started = now;
                    orders.push(Order::RestartWorker(w));
                }
                SlotState::Running(seen) if now - seen > self.deadline => {
                    slot.state = SlotState::Killing;
                    orders.push(Order::KillWorker(w));
                    orders.push(Order::Log(format!(
                        "sim-worker {w} silent for {:.1} s (hung or stopped): killing it; it is restarted",
                        now - seen
                    )));
                }
                SlotState::Starting(at) if now - at > WORKER_START_S.max(self.deadline) => {
                    slot.state = SlotState::Killing;
                    orders.push(Order::KillWorker(w));
                    orders.push(Order::Log(format!(
                        "sim-worker {w} not ready {:.0} s after its start: killing it",
                        now - at
                    )));
                }
                _ => {}
            }
        }
        orders
    }

    pub fn restarts(&self) -> u32 {
        self.restarts
    }

    /// Slots not running: restarted and not ready yet, waiting, or down.
    pub fn down(&self) -> u32 {
        let n = self
            .slots
            .iter()
            .filter(|s| s.restarted || matches!(s.state, SlotState::Down | SlotState::Killing))
            .count();
        u32::try_from(n).unwrap_or(u32::MAX)
    }

    /// Whether no worker runs and none will be restarted.
    pub(super) fn exhausted(&self) -> bool {
        self.slots.iter().all(|s| s.state == SlotState::Down)
    }
}
