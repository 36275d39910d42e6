//! selfplan from Python (`import selfplan`): a scenario with its reduced inventory and filter
//! report, the simulator (one plan, a batch on threads with the GIL released, a plan's trace) and
//! the planner. A thin binding: every figure comes from the coordinator's library as the CLI has
//! it, and every error is a Python exception carrying the CLI's message (`selfplan.Error`, a
//! `ValueError`); nothing here aborts the interpreter.

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use selfplan_coordinator::formats::trace::trace_plan;
use selfplan_coordinator::search::evaluate::map_in_order;
use selfplan_coordinator::{Scenario as CoScenario, apply_filters, error_chain, load_robot};
use selfplan_proto::{Evaluation as CoEvaluation, ModuleId};
use selfplan_sim::{Evaluator, IncrementalSpec, Simulator};
use std::path::{Path, PathBuf};
use std::sync::Arc;

mod plan;

pyo3::create_exception!(
    _selfplan,
    Error,
    PyValueError,
    "A scenario, plan or option selfplan refuses; the message is the CLI's."
);

fn error(e: &dyn std::error::Error) -> PyErr {
    Error::new_err(error_chain(e))
}

/// A value as Python sees its JSON (dicts, lists, numbers, None).
fn to_python<'py, T: serde::Serialize>(py: Python<'py>, v: &T) -> PyResult<Bound<'py, PyAny>> {
    let text = serde_json::to_string(v).map_err(|e| error(&e))?;
    py.import("json")?.call_method1("loads", (text,))
}

/// What a scenario is made from, so that a copy (a pickle, another process) is the same one.
#[derive(Clone, Debug)]
struct Source {
    text: String,
    /// The path the text is read as (its robot and inventory files are found beside it).
    path: PathBuf,
}

/// A scenario ready to simulate: its simulator, reduced inventory and a state store shared by
/// every batch (incremental evaluation).
#[pyclass(module = "selfplan", frozen)]
#[derive(Debug)]
struct Scenario {
    source: Source,
    sc: CoScenario,
    sim: Arc<Simulator>,
    evaluator: Arc<Evaluator>,
    genes: Vec<ModuleId>,
}

fn scenario_of(source: Source) -> PyResult<Scenario> {
    let path = source.path.clone();
    let sc = CoScenario::from_bytes(source.text.as_bytes(), &path, &|rel| {
        let rp = path.parent().unwrap_or(Path::new(".")).join(rel);
        load_robot(&rp).map(|r| (r, Some(rp)))
    })
    .map_err(|e| error(&e))?;
    let sim = selfplan_coordinator::build_sim(&sc).map_err(|e| error(&e))?;
    let genes = apply_filters(sc.inventory(), &sc.task, &sc.robot)
        .reduced
        .ids();
    Ok(Scenario {
        source,
        sc,
        sim: Arc::new(sim),
        evaluator: Arc::new(Evaluator::new(IncrementalSpec::default())),
        genes,
    })
}

/// One plan's figures, as `selfplan verify` prints them.
#[pyclass(module = "selfplan", frozen, get_all)]
#[derive(Clone, Debug)]
struct Evaluation {
    executed: u32,
    fitness: f64,
    reached: bool,
    /// Joules.
    energy: f64,
    /// Metres to the goal.
    distance: f64,
    /// The violated constraint (`static_stability`, ...), or None.
    stop: Option<String>,
    stop_detail: Option<String>,
    /// The 1-based module it stopped at, or None.
    stop_module: Option<u32>,
}

impl From<&CoEvaluation> for Evaluation {
    fn from(e: &CoEvaluation) -> Self {
        Evaluation {
            executed: e.executed,
            fitness: e.fitness,
            reached: e.reached,
            energy: e.energy,
            distance: e.distance,
            stop: e.stop.as_ref().map(|s| s.constraint.name().to_string()),
            stop_detail: e.stop.as_ref().map(|s| s.detail.clone()),
            stop_module: e.stop.as_ref().map(|s| s.module_index + 1),
        }
    }
}

#[pymethods]
impl Evaluation {
    fn __repr__(&self) -> String {
        format!(
            "Evaluation(executed={}, fitness={}, reached={}, energy={}, distance={}, stop={:?})",
            self.executed,
            self.fitness,
            if self.reached { "True" } else { "False" },
            self.energy,
            self.distance,
            self.stop
        )
    }
}

impl Scenario {
    /// `plan` as module ids of this scenario's inventory; an error names the first that is not.
    fn ids(&self, plan: &[u16]) -> PyResult<Vec<ModuleId>> {
        let inv = self.sc.inventory();
        plan.iter()
            .enumerate()
            .map(|(i, &g)| {
                let id = ModuleId(g);
                if inv.contains(id) {
                    Ok(id)
                } else {
                    Err(Error::new_err(format!(
                        "plan[{i}] = {g}: not a module id of the inventory"
                    )))
                }
            })
            .collect()
    }
}

#[pymethods]
impl Scenario {
    /// Reads a scenario file (its robot and inventory files beside it).
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Scenario> {
        let bytes = selfplan_coordinator::formats::files::read_input(
            &path,
            selfplan_coordinator::formats::files::FileKind::Scenario,
        )
        .map_err(|e| Error::new_err(format!("{}: {}", path.display(), error_chain(&e))))?;
        let text = String::from_utf8(bytes)
            .map_err(|e| Error::new_err(format!("{}: not UTF-8: {e}", path.display())))?;
        scenario_of(Source { text, path })
    }

    /// A scenario given as text, read as if it were the file `base_dir/name` (its robot and
    /// inventory files are found relative to `base_dir`).
    #[staticmethod]
    #[pyo3(signature = (text, base_dir = PathBuf::from("."), name = "scenario.toml".to_string()))]
    fn from_toml(text: String, base_dir: PathBuf, name: String) -> PyResult<Scenario> {
        scenario_of(Source {
            text,
            path: base_dir.join(name),
        })
    }

    #[getter]
    fn name(&self) -> String {
        self.sc.name.clone()
    }

    #[getter]
    fn path(&self) -> PathBuf {
        self.source.path.clone()
    }

    /// The scenario's TOML text.
    #[getter]
    fn text(&self) -> String {
        self.source.text.clone()
    }

    /// The scenario text's SHA-256, as plan files record it.
    #[getter]
    fn sha256(&self) -> String {
        self.sc.sha256.clone()
    }

    /// The scenario's `[ga]` settings (population, tournament, rates, lengths, ...), as a dict.
    #[getter]
    fn ga<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, &self.sc.ga)
    }

    /// The scenario's `[stop]` rules (`max_evaluations`, `max_generations`, `stop_on_goal`, ...).
    #[getter]
    fn stop<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, &self.sc.stop)
    }

    /// The scenario's `[islands]`: `count`, `topology`, `interval`, `migrants`, `strategies`.
    #[getter]
    fn islands<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let i = &self.sc.islands;
        let d = PyDict::new(py);
        d.set_item("count", i.count)?;
        d.set_item("topology", &i.topology)?;
        d.set_item("interval", i.interval)?;
        d.set_item("migrants", i.migrants)?;
        d.set_item("strategies", to_python(py, &i.strategies)?)?;
        Ok(d.into_any())
    }

    /// The longest plan the search makes.
    #[getter]
    fn max_length(&self) -> usize {
        self.sc.ga.max_length
    }

    /// The reduced inventory: (id, name) of every module the filters leave, by id.
    #[getter]
    fn inventory(&self) -> Vec<(u16, String)> {
        let inv = self.sc.inventory();
        self.genes
            .iter()
            .map(|id| {
                let name = inv
                    .get(*id)
                    .map(|m| m.description.clone())
                    .or_else(|| inv.get_macro(*id).map(|m| m.name.clone()))
                    .unwrap_or_default();
                (id.get(), name)
            })
            .collect()
    }

    /// Every module the filter hierarchy removes: dicts of `id`, `name`, `level` (`task`, `robot`
    /// or `physics`), `filter` (its name, `no-manipulation` say) and `reason`.
    fn filters<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        let report = apply_filters(self.sc.inventory(), &self.sc.task, &self.sc.robot);
        report
            .removed
            .iter()
            .map(|r| {
                let d = PyDict::new(py);
                d.set_item("id", r.id.get())?;
                d.set_item("name", &r.description)?;
                d.set_item("level", r.level.name())?;
                d.set_item("filter", r.filter)?;
                d.set_item("reason", &r.reason)?;
                Ok(d)
            })
            .collect()
    }

    /// Simulates one plan (module ids) from the start pose.
    fn simulate(&self, py: Python<'_>, plan: Vec<u16>) -> PyResult<Evaluation> {
        let ids = self.ids(&plan)?;
        let sim = Arc::clone(&self.sim);
        Ok(Evaluation::from(&py.detach(move || sim.evaluate(&ids))))
    }

    /// Simulates plans on `threads` threads (default: the machine's cores) with the GIL released,
    /// resuming each from the states kept of plans that share its beginning; the results in the
    /// plans' order, each the same as `simulate` gives.
    #[pyo3(signature = (plans, threads = None))]
    fn simulate_many(
        &self,
        py: Python<'_>,
        plans: Vec<Vec<u16>>,
        threads: Option<usize>,
    ) -> PyResult<Vec<Evaluation>> {
        let ids = plans
            .iter()
            .map(|p| self.ids(p))
            .collect::<PyResult<Vec<_>>>()?;
        let threads = threads.unwrap_or_else(|| {
            std::thread::available_parallelism().map_or(1, std::num::NonZero::get)
        });
        if threads == 0 {
            return Err(Error::new_err("threads = 0: must be at least 1"));
        }
        let (sim, ev) = (Arc::clone(&self.sim), Arc::clone(&self.evaluator));
        let results =
            py.detach(move || map_in_order(&ids, threads, |p| ev.evaluate(&sim, p).0.evaluation));
        Ok(results.iter().map(Evaluation::from).collect())
    }

    /// The plan's trace: one dict per checked phase of every executed module, the lines
    /// `selfplan verify --trace` writes.
    fn trace<'py>(&self, py: Python<'py>, plan: Vec<u16>) -> PyResult<Vec<Bound<'py, PyAny>>> {
        let ids = self.ids(&plan)?;
        let (lines, _) = trace_plan(&self.sim, &ids);
        let json = py.import("json")?;
        lines
            .iter()
            .map(|l| {
                let text = serde_json::to_string(l).map_err(|e| error(&e))?;
                json.call_method1("loads", (text,))
            })
            .collect()
    }

    /// Pickles as its text and path: unpickled, the same scenario (its files read again).
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, (String, PathBuf))> {
        let f = py
            .import("selfplan._selfplan")?
            .getattr("_scenario_from_source")?;
        Ok((f, (self.source.text.clone(), self.source.path.clone())))
    }

    fn __repr__(&self) -> String {
        format!(
            "Scenario({:?}, {})",
            self.sc.name,
            self.source.path.display()
        )
    }
}

/// Rebuilds a pickled scenario.
#[pyfunction]
fn _scenario_from_source(text: String, path: PathBuf) -> PyResult<Scenario> {
    scenario_of(Source { text, path })
}

#[pymodule]
fn _selfplan(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Scenario>()?;
    m.add_class::<Evaluation>()?;
    m.add_function(wrap_pyfunction!(_scenario_from_source, m)?)?;
    m.add_function(wrap_pyfunction!(plan::_plan_in_process, m)?)?;
    m.add("Error", m.py().get_type::<Error>())?;
    Ok(())
}
