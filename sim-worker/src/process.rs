//! The sim-worker process (feature `process`): evaluates the plans islands send it with the
//! simulator and answers each with one result, over iceoryx2. Started by `selfplan plan`, not by
//! hand: the coordinator runs its own executable under the name [`WORKER_NAME`], and the
//! `selfplan-sim-worker` binary is this code on its own. Exit codes: those of
//! [`selfplan_child`].

use crate::{SimError, WorkerSpec};
use selfplan_child::{self as child, SignalError};
use selfplan_proto::services::{self as ipc, IpcError, ResultPublisher, WakeNotifier};
use selfplan_proto::wire::{ControlKind, EvalResult, Report, ReportKind};
use selfplan_proto::{MessageKind, ModuleId, PROTOCOL_VERSION, Wake, check_plan};
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::time::Duration;

/// How often an idle worker looks at its parent.
const TICK: Duration = Duration::from_millis(200);
/// How often a worker says it is alive (idle or busy, between plans): the coordinator kills
/// and restarts one silent past `--worker-deadline`.
const ALIVE_EVERY: Duration = Duration::from_millis(500);

/// The name the process runs under (its `argv[0]`).
pub const WORKER_NAME: &str = "selfplan-sim-worker";

/// Why a sim-worker process stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum WorkerError {
    #[error("cannot build the simulator")]
    Simulator(#[source] SimError),
    #[error(transparent)]
    Signal(#[from] SignalError),
    #[error(transparent)]
    Ipc(#[from] IpcError),
}

/// The process's entry, with its command line (`args[0]` is the program name).
pub fn main(args: Vec<std::ffi::OsString>) -> ExitCode {
    child::child_main(
        WORKER_NAME,
        "One sim-worker of a selfplan run (started by `selfplan plan`)",
        "slot",
        args,
        |spec: WorkerSpec, slot| run(&spec, slot),
    )
}

fn run(spec: &WorkerSpec, slot: u32) -> Result<(), WorkerError> {
    let layout = &spec.layout;
    let run = layout.run_id;
    let sim = spec.simulator().map_err(WorkerError::Simulator)?;
    let evaluator = crate::Evaluator::new(spec.incremental);
    let term = child::termination_flag()?;
    let node = ipc::create_node(&format!("selfplan-sim-worker-{slot}"))?;
    let work = layout.work(&node, slot)?.subscriber()?;
    let mut results: Vec<ResultPublisher> = Vec::new();
    let mut wakes: Vec<WakeNotifier> = Vec::new();
    for i in 0..layout.islands {
        results.push(layout.results(&node, i)?.publisher()?);
        wakes.push(layout.wake(&node, Wake::Island(i))?.notifier()?);
    }
    let report = layout.report(&node)?.publisher()?;
    let coordinator = layout.wake(&node, Wake::Coordinator)?.notifier()?;
    let control = layout.control(&node)?.subscriber()?;
    let listener = layout.wake(&node, Wake::Worker(slot))?.listener()?;
    let ready = Report {
        version: PROTOCOL_VERSION,
        kind: ReportKind::WorkerReady as u16,
        from: slot,
        run,
        ..Report::default()
    };
    ipc::send_fixed(&report, ready).map_err(IpcError::port("report ready"))?;
    coordinator
        .notify()
        .map_err(IpcError::port("wake the coordinator"))?;
    let mut dropped = 0u64;
    let alive = Report {
        kind: ReportKind::WorkerAlive as u16,
        ..ready
    };
    let mut said = std::time::Instant::now();
    let mut heartbeat = |evaluator: &crate::Evaluator| {
        if said.elapsed() >= ALIVE_EVERY {
            said = std::time::Instant::now();
            let st = evaluator.stats();
            let alive = Report {
                simulations: st.plans,
                modules: st.modules_applied,
                applied: st.modules_applied,
                resumed: st.resumed,
                store_bytes: st.bytes,
                ..alive
            };
            if let Err(e) = ipc::send_fixed(&report, alive) {
                tracing::warn!(worker = slot, "cannot say it is alive: {e}");
            }
            if let Err(e) = coordinator.notify() {
                tracing::warn!(worker = slot, "cannot wake the coordinator: {e:?}");
            }
        }
    };
    loop {
        heartbeat(&evaluator);
        if term.load(Ordering::SeqCst) {
            break;
        }
        if child::parent_gone(spec.parent) {
            tracing::warn!(worker = slot, "the coordinator is gone; exiting");
            break;
        }
        let mut shutdown = false;
        while let Some(c) = control
            .receive()
            .map_err(IpcError::port("control receive"))?
        {
            if c.payload().kind_for(run) == Some(ControlKind::Shutdown) {
                shutdown = true;
            }
        }
        if shutdown {
            break;
        }
        // Evaluate everything queued; wake an island when its run of plans in the queue ends.
        let mut pending_wake: Option<u32> = None;
        while let Some(sample) = work.receive().map_err(IpcError::port("work receive"))? {
            let h = *sample.user_header();
            if let Err(why) = check_plan(&h, sample.payload(), MessageKind::Evaluate, &spec.rules) {
                dropped += 1;
                tracing::warn!(
                    worker = slot,
                    dropped,
                    reason = why.name(),
                    "dropped a malformed plan request: {why}"
                );
                continue;
            }
            let plan: Vec<ModuleId> = sample.payload().iter().copied().map(ModuleId).collect();
            drop(sample);
            heartbeat(&evaluator);
            if let Some(m) = spec.crash_modulo
                && m > 0
                && h.plan_hash.is_multiple_of(m)
            {
                eprintln!(
                    "selfplan-sim-worker {slot}: fault injection: aborting on plan {:#x}",
                    h.plan_hash
                );
                std::process::abort();
            }
            if let Some(prev) = pending_wake
                && prev != h.island
            {
                wake(&wakes, prev, slot);
            }
            let (kept, mismatch) = evaluator.evaluate(&sim, &plan);
            if let Some(m) = mismatch {
                tracing::error!(
                    worker = slot,
                    plan = h.plan_hash,
                    resumed_at = m.resumed_at,
                    "incremental evaluation mismatch: resumed {:?}, from the start {:?} (the \
                     latter is used)",
                    m.resumed,
                    m.full
                );
            }
            let r = EvalResult::answer_costed(
                &h,
                slot,
                &kept.evaluation,
                kept.applied,
                kept.resumed_at,
            );
            match ipc::send_fixed(&results[h.island as usize], r) {
                Ok(n) if n > 0 => {}
                // The island is gone (it finished, or died): nobody waits for this result.
                Ok(_) => tracing::debug!(
                    worker = slot,
                    island = h.island,
                    "result for a departed island"
                ),
                Err(e) => tracing::warn!(
                    worker = slot,
                    island = h.island,
                    "result not delivered: {e}"
                ),
            }
            pending_wake = Some(h.island);
        }
        if let Some(i) = pending_wake {
            wake(&wakes, i, slot);
        }
        ipc::wait_for_wake(&listener, TICK)?;
    }
    Ok(())
}

fn wake(wakes: &[WakeNotifier], island: u32, slot: u32) {
    if let Some(n) = wakes.get(island as usize)
        && let Err(e) = n.notify()
    {
        tracing::warn!(worker = slot, island, "cannot wake island: {e:?}");
    }
}
