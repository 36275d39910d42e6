//! A scenario prepared for search ([`Prepared`]): its simulator, started where the robot
//! stands, and the reduced inventory the filter hierarchy leaves; the one check of a
//! re-planning's executed modules ([`prepare_replan`]).

use crate::decide::filters::apply_filters;
use crate::formats::scenario::Scenario;
use crate::run::error::SearchError;
use selfplan_proto::{Inventory, ModuleId, Plan};
use selfplan_sim::{SimError, SimRecipe, Simulator};

fn bad(msg: String) -> SearchError {
    SearchError::BadInput(msg)
}

/// A scenario ready to search: its simulator and reduced inventory, and where the search
/// starts (from the start pose, or after modules the robot executed already).
#[derive(Debug)]
pub struct Prepared {
    pub sc: Scenario,
    /// What the run's simulators are built from (this one, the workers', the islands'), with
    /// the modules the robot has executed already (`replan`: the search plans what follows).
    pub recipe: SimRecipe,
    /// The simulator of `recipe`.
    pub sim: Simulator,
    pub genes: Vec<ModuleId>,
    pub inv: Inventory,
    /// Plans that seed the first populations beside random ones (`replan`: the rest of the
    /// old plan).
    pub warm: Vec<Plan>,
}

impl Prepared {
    /// Modules the robot has executed already (`replan`).
    pub fn prefix(&self) -> &[ModuleId] {
        &self.recipe.prefix
    }
}

/// The simulator of a scenario from the start pose.
pub fn build_sim(sc: &Scenario) -> Result<Simulator, SearchError> {
    sc.recipe(Vec::new())
        .build()
        .map_err(|source| SearchError::Simulator {
            path: sc.path.clone(),
            source,
        })
}

/// Builds the simulator and applies the filter hierarchy.
pub fn prepare(sc: Scenario) -> Result<Prepared, SearchError> {
    prepare_after(sc, Vec::new(), Vec::new())
}

/// [`prepare`] for a robot that has executed `prefix` already (refused, exit 2, when a module
/// of it cannot run on this scenario), the search seeded with `warm` plans.
pub fn prepare_after(
    sc: Scenario,
    prefix: Vec<ModuleId>,
    warm: Vec<Plan>,
) -> Result<Prepared, SearchError> {
    let inv = sc.inventory().clone();
    let recipe = sc.recipe(prefix);
    let sim = recipe.build().map_err(|source| SearchError::Simulator {
        path: sc.path.clone(),
        source,
    })?;
    let genes = apply_filters(&inv, &sc.task, &sc.robot).reduced.ids();
    Ok(Prepared {
        sc,
        recipe,
        sim,
        genes,
        inv,
        warm,
    })
}

/// A re-planning on `sc` after the first `k` modules of `old` (named `label` in messages):
/// refused (exit 2) if `k` is past its end, if those modules reach the goal before their end, or
/// if one of them cannot run on `sc`'s terrain. The rest of `old` warm-starts the search.
pub fn prepare_replan(
    sc: Scenario,
    old: &[ModuleId],
    k: usize,
    label: &str,
) -> Result<Prepared, SearchError> {
    if k > old.len() {
        return Err(bad(format!(
            "--executed {k}: {label} has {} modules",
            old.len()
        )));
    }
    let (done, rest) = old.split_at(k);
    let at_goal = build_sim(&sc)?.evaluate(done);
    if at_goal.reached && (at_goal.executed as usize) < k {
        return Err(bad(format!(
            "--executed {k}: on {} the robot reaches the goal after module #{} of {label}: nothing is left to plan",
            sc.path.display(),
            at_goal.executed,
        )));
    }
    let warm = if rest.is_empty() {
        Vec::new()
    } else {
        vec![rest.to_vec()]
    };
    prepare_after(sc, done.to_vec(), warm).map_err(|e| match e {
        SearchError::Simulator {
            source: source @ SimError::PrefixStops { .. },
            ..
        } => SearchError::CannotBeThere {
            label: label.to_string(),
            k,
            source,
        },
        other => other,
    })
}
