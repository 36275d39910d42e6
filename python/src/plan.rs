//! `selfplan.plan(..., in_process=True)`: the island search of `selfplan plan --in-process` run
//! by the coordinator's library in this process, with the GIL released, its `--progress` events
//! handed to a Python callable, and its plan file (verified by a simulation from the start, as
//! the CLI writes it) given back as JSON text for `selfplan._plan` to wrap.
//!
//! Ctrl-C (a pending `KeyboardInterrupt`) and an exception raised by the callable stop the
//! search at its next generation and are raised in place of a result.

use crate::{Scenario, error};
use pyo3::prelude::*;
use selfplan_coordinator::decide::progress::{Event, Progressor, Summary, end_of};
use selfplan_coordinator::{PlanFile, RunView, SearchFlags};
use selfplan_island::Progress;
use selfplan_proto::wire::Report;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// The events of one search, to a Python callable; and the check for Ctrl-C at each generation.
struct CallbackView {
    progress: Progressor,
    started: Instant,
    callback: Option<Py<PyAny>>,
    /// The first exception (the callable's, or `KeyboardInterrupt`): the search is stopped.
    failed: Option<PyErr>,
    interrupted: Arc<AtomicBool>,
}

impl CallbackView {
    /// Hands `events` to the callable as dicts (JSON decoded, as `--progress` writes them), after
    /// running Python's pending signal handlers; a failure stops the search.
    fn emit(&mut self, events: &[Event]) {
        if self.failed.is_some() {
            return;
        }
        let lines: Vec<String> = events
            .iter()
            .map(|e| serde_json::to_string(e).unwrap_or_default())
            .collect();
        let callback = self.callback.as_ref();
        let result = Python::attach(|py| -> PyResult<()> {
            py.check_signals()?;
            let Some(cb) = callback else { return Ok(()) };
            let json = py.import("json")?;
            for line in lines {
                cb.call1(py, (json.call_method1("loads", (line,))?,))?;
            }
            Ok(())
        });
        if let Err(e) = result {
            self.failed = Some(e);
            self.interrupted.store(true, Ordering::SeqCst);
        }
    }

    fn now(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }
}

impl RunView for CallbackView {
    fn note(&mut self, msg: &str) {
        let e = self.progress.fault(msg);
        self.emit(&[e]);
    }

    fn islands(&mut self, latest: &[Option<Report>], summary: &Summary) {
        let t = self.now();
        let events = self.progress.on_reports(t, latest, summary);
        self.emit(&events);
    }

    fn lockstep(&mut self, p: &Progress) {
        let t = self.now();
        let events = self.progress.on_lockstep(t, p);
        self.emit(&events);
    }

    fn finish(&mut self) {}
}

/// The search of `scenario` with `seed` in this process; the plan file as JSON text.
#[pyfunction]
#[pyo3(signature = (scenario, seed = 1, islands = None, threads = None, max_evaluations = None, progress = None))]
pub fn _plan_in_process(
    py: Python<'_>,
    scenario: &Scenario,
    seed: u64,
    islands: Option<u32>,
    threads: Option<usize>,
    max_evaluations: Option<u64>,
    progress: Option<Py<PyAny>>,
) -> PyResult<String> {
    let flags = SearchFlags {
        islands,
        threads,
        max_evaluations,
        in_process: true,
        quiet: true,
        ..SearchFlags::default()
    };
    let sc = scenario.sc.clone();
    // The flags are checked before anything is shown, as the CLI does.
    selfplan_coordinator::resolve(&flags, &sc, None).map_err(|e| error(&e))?;
    let p = selfplan_coordinator::prepare(sc).map_err(|e| error(&e))?;
    let started = Instant::now();
    let mut view = CallbackView {
        progress: Progressor::new(1.0),
        started,
        callback: progress,
        failed: None,
        interrupted: Arc::new(AtomicBool::new(false)),
    };
    view.emit(&[selfplan_coordinator::view::start_event(&flags, &p, seed, 0)]);
    let interrupted = Arc::clone(&view.interrupted);
    let (outcome, mut view) = py.detach(move || {
        let out = selfplan_coordinator::search(&flags, &p, seed, &interrupted, &mut view);
        let file = out.and_then(|o| PlanFile::of_search(p, seed, o, started, None));
        (file, view)
    });
    if let Some(e) = view.failed.take() {
        return Err(e);
    }
    let file = outcome.map_err(|e| error(&e))?;
    view.emit(&[end_of(&file)]);
    if let Some(e) = view.failed.take() {
        return Err(e);
    }
    serde_json::to_string(&file).map_err(|e| error(&e))
}
