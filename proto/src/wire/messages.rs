//! The fixed-size `#[repr(C)]` messages of one host's iceoryx2 services: a worker's
//! [`EvalResult`], a process's [`Report`] and the coordinator's [`Control`]. Every byte is a
//! named field (padding is explicit and zero), so a message's layout is the same wherever it is
//! built; the size and alignment of each are asserted at compile time below.

use super::plan::{PROTOCOL_VERSION, PlanHeader, encode_stop, wire_evaluation};
#[cfg(feature = "ipc")]
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// Evaluation of one plan, as a worker answers it. Fixed size.
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
#[cfg_attr(
    feature = "ipc",
    derive(ZeroCopySend),
    type_name("selfplan.EvalResult.v3")
)]
#[repr(C)]
pub struct EvalResult {
    pub version: u16,
    /// The stop, as [`encode_stop`] writes it.
    pub constraint: u8,
    pub reached: u8,
    pub worker: u32,
    pub run: u64,
    pub island: u32,
    pub index: u32,
    pub generation: u64,
    pub attempt: u32,
    pub executed: u32,
    pub plan_hash: u64,
    pub fitness: f64,
    pub energy: f64,
    pub distance: f64,
    /// Index and id of the module that stopped the plan.
    pub stop_index: u32,
    pub stop_module: u16,
    /// Zero; makes the tail padding a field.
    pub reserved: [u8; 2],
    /// Modules the worker applied for this plan (a macro counts its constituents): fewer than
    /// the plan's executed modules when it resumed from a kept state.
    pub applied: u32,
    /// Genes a kept state stood for (0: simulated from the start).
    pub resumed_at: u32,
}

/// What an island or worker tells the coordinator. Fixed size.
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("selfplan.Report.v3"))]
#[repr(C)]
pub struct Report {
    pub version: u16,
    /// A [`ReportKind`].
    pub kind: u16,
    /// Island number, or worker slot for [`ReportKind::WorkerReady`] and
    /// [`ReportKind::WorkerAlive`].
    pub from: u32,
    pub run: u64,
    /// Generations completed (after the generation's migration).
    pub generation: u64,
    pub evaluations: u64,
    pub simulations: u64,
    /// Modules the workers simulated for this island (executed, plus the one that stopped each
    /// plan): the measure of simulation work.
    pub modules: u64,
    pub best_fitness: f64,
    pub stall: u64,
    pub migrants_sent: u64,
    pub migrants_accepted: u64,
    pub migrants_refused: u64,
    /// Messages this process could not deliver (a full buffer).
    pub undelivered: u64,
    /// Results dropped: late answers of hung workers, duplicates.
    pub late_results: u64,
    pub retried: u64,
    pub quarantined: u64,
    pub restarts: u64,
    /// Whether the island's best plan reaches the goal (0 or 1).
    pub reached: u8,
    /// Zero; makes the tail padding a field.
    pub reserved: [u8; 7],
    /// Modules the workers applied for this island (less than `modules` where plans resumed
    /// from kept states); for a worker's report, modules it applied in all.
    pub applied: u64,
    /// Plans that resumed from a kept state (an island's, or a worker's in all).
    pub resumed: u64,
    /// A worker's report: bytes its state store holds now; an island's: 0.
    pub store_bytes: u64,
}

/// What a [`Report`] says.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u16)]
pub enum ReportKind {
    /// An island finished a generation.
    Progress = 1,
    /// An island stopped evolving (told to, or a stopping rule of its own) and waits to be
    /// shut down; its last Progress and Best reports are final.
    Finished = 2,
    /// A worker is subscribed and ready for plans.
    WorkerReady = 3,
    /// An island is alive (sent when it has reported nothing else for a second: while it
    /// waits at a barrier, say); `generation` is the generations it has completed.
    IslandAlive = 4,
    /// A worker is alive (sent every half second, between plans), `from` its slot: a worker
    /// silent past the deadline is hung, and is killed and restarted.
    WorkerAlive = 5,
    /// An island wrote its state after `generation` (before breeding the next) into the run
    /// directory, for the coordinator's checkpoint.
    Saved = 6,
}

/// The coordinator's orders. Fixed size.
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
#[cfg_attr(
    feature = "ipc",
    derive(ZeroCopySend),
    type_name("selfplan.Control.v2")
)]
#[repr(C)]
pub struct Control {
    pub version: u16,
    /// A [`ControlKind`].
    pub kind: u16,
    pub target: u32,
    pub run: u64,
    pub value: u64,
}

/// What a [`Control`] orders.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u16)]
pub enum ControlKind {
    /// Evolve up to generation `value`, then finish (deterministic stop).
    StopAt = 1,
    /// Finish now.
    StopNow = 2,
    /// Worker slot `target` died: resend what it held.
    WorkerLost = 3,
    /// Worker slot `target` is (again) ready.
    WorkerUp = 4,
    /// Island `target` died: do not wait for its migrants.
    IslandLost = 5,
    /// Exit.
    Shutdown = 6,
}

impl Control {
    /// An order of `kind` for the run.
    pub fn new(run: u64, kind: ControlKind, target: u32, value: u64) -> Control {
        Control {
            version: PROTOCOL_VERSION,
            kind: kind as u16,
            target,
            run,
            value,
        }
    }

    /// The order, if the message is of this protocol and run.
    pub fn kind_for(&self, run: u64) -> Option<ControlKind> {
        if self.version != PROTOCOL_VERSION || self.run != run {
            return None;
        }
        Some(match self.kind {
            1 => ControlKind::StopAt,
            2 => ControlKind::StopNow,
            3 => ControlKind::WorkerLost,
            4 => ControlKind::WorkerUp,
            5 => ControlKind::IslandLost,
            6 => ControlKind::Shutdown,
            _ => return None,
        })
    }
}

impl Report {
    /// The report's kind, if the message is of this protocol and run.
    pub fn kind_for(&self, run: u64) -> Option<ReportKind> {
        if self.version != PROTOCOL_VERSION || self.run != run {
            return None;
        }
        Some(match self.kind {
            1 => ReportKind::Progress,
            2 => ReportKind::Finished,
            3 => ReportKind::WorkerReady,
            4 => ReportKind::IslandAlive,
            5 => ReportKind::WorkerAlive,
            6 => ReportKind::Saved,
            _ => return None,
        })
    }
}

/// Whether a worker result is of this protocol and run.
pub fn result_is_for(r: &EvalResult, run: u64) -> bool {
    r.version == PROTOCOL_VERSION && r.run == run
}

impl EvalResult {
    /// The result of `eval` for a plan `request` asked for, answered by `worker`.
    pub fn answer(request: &PlanHeader, worker: u32, eval: &crate::Evaluation) -> EvalResult {
        let (constraint, stop_index, stop_module) = encode_stop(eval.stop.as_ref());
        EvalResult {
            version: PROTOCOL_VERSION,
            constraint,
            reached: u8::from(eval.reached),
            worker,
            run: request.run,
            island: request.island,
            index: request.index,
            generation: request.generation,
            attempt: request.attempt,
            executed: eval.executed,
            plan_hash: request.plan_hash,
            fitness: eval.fitness,
            energy: eval.energy,
            distance: eval.distance,
            stop_index,
            stop_module,
            reserved: [0; 2],
            applied: 0,
            resumed_at: 0,
        }
    }

    /// [`EvalResult::answer`] with what the evaluation cost.
    pub fn answer_costed(
        request: &PlanHeader,
        worker: u32,
        eval: &crate::Evaluation,
        applied: u64,
        resumed_at: usize,
    ) -> EvalResult {
        EvalResult {
            applied: u32::try_from(applied).unwrap_or(u32::MAX),
            resumed_at: u32::try_from(resumed_at).unwrap_or(u32::MAX),
            ..EvalResult::answer(request, worker, eval)
        }
    }

    /// The evaluation it carries. The stop's free-text detail does not travel (the GA does not
    /// read it; the coordinator re-simulates the final plan and reports it in full).
    pub fn evaluation(&self) -> crate::Evaluation {
        wire_evaluation(
            self.fitness,
            self.executed,
            self.reached,
            self.energy,
            self.distance,
            (self.constraint, self.stop_index, self.stop_module),
        )
    }
}

// Sizes and alignments: a field added, removed or reordered shows here first. Each size is
// the sum of the fields' sizes, so no padding is implicit.
const _: () = {
    assert!(std::mem::size_of::<EvalResult>() == 88 && std::mem::align_of::<EvalResult>() == 8);
    assert!(std::mem::size_of::<Report>() == 160 && std::mem::align_of::<Report>() == 8);
    assert!(std::mem::size_of::<Control>() == 24 && std::mem::align_of::<Control>() == 8);
};

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layout::run_id;
    use crate::{Constraint, Evaluation, ModuleId, Stop};

    #[test]
    fn a_result_carries_every_field_the_ga_reads() {
        let req = PlanHeader {
            run: 7,
            island: 2,
            index: 5,
            attempt: 1,
            generation: 9,
            ..PlanHeader::default()
        };
        for constraint in Constraint::ALL {
            let e = Evaluation {
                fitness: 12.25,
                executed: 4,
                reached: false,
                energy: 3.5,
                distance: 0.25,
                stop: Some(Stop {
                    constraint,
                    module_index: 4,
                    module: ModuleId(101),
                    detail: "x".into(),
                }),
            };
            let r = EvalResult::answer(&req, 3, &e);
            assert!(result_is_for(&r, 7));
            assert!(!result_is_for(&r, 8));
            let back = r.evaluation();
            assert_eq!(back.fitness.to_bits(), e.fitness.to_bits());
            assert_eq!(back.stop.as_ref().map(|s| s.constraint), Some(constraint));
            assert_eq!(back.stop.as_ref().map(|s| s.module_index), Some(4));
            assert_eq!((r.island, r.index, r.attempt, r.worker), (2, 5, 1, 3));
        }
    }

    #[test]
    fn orders_and_reports_of_another_run_or_version_are_ignored() {
        let c = Control::new(5, ControlKind::StopAt, 0, 40);
        assert_eq!(c.kind_for(5), Some(ControlKind::StopAt));
        assert_eq!(c.kind_for(6), None);
        assert_eq!(Control { version: 9, ..c }.kind_for(5), None);
        assert_eq!(Control { kind: 99, ..c }.kind_for(5), None);
        let r = Report {
            version: PROTOCOL_VERSION,
            kind: ReportKind::Finished as u16,
            run: 5,
            ..Report::default()
        };
        assert_eq!(r.kind_for(5), Some(ReportKind::Finished));
        assert_eq!(Report { kind: 0, ..r }.kind_for(5), None);
        assert_ne!(run_id("a"), run_id("b"));
    }
}
