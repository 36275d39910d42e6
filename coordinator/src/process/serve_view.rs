//! `selfplan/view`, the planning service's viewer pages ([`crate::page`]): a query's payload is
//! `{"job": "<id>"}` for a plan the service made (one of the last [`MADE_KEPT`] jobs that
//! answered with a plan), or `{"scenario": "<TOML text>", "path": "...", "plan": [ids]}` for a
//! plan sent in (its scenario read as `selfplan/plan` reads one, within `--allow-dir`). The reply
//! is the page's HTML, the page `selfplan view` writes; an error reply names the problem.

use crate::formats::scenario::{Scenario, ScenarioError};
use crate::page::{page_html, scene_of};
use crate::run::error::SearchError;
use selfplan_proto::{Inventory, ModuleId};
use selfplan_sim::SimRecipe;
use serde::Deserialize;
use std::path::Path;
use std::sync::Arc;

/// Jobs whose plans the service keeps for `selfplan/view` (the oldest forgotten first).
pub const MADE_KEPT: usize = 64;

/// What a page of a plan the service made is drawn from.
#[derive(Debug)]
pub struct Made {
    pub job: String,
    /// The job's simulator's recipe (a re-plan's starts after the executed modules).
    pub recipe: SimRecipe,
    pub inventory: Inventory,
    pub plan: Vec<ModuleId>,
    pub scenario: String,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ViewRequest {
    #[serde(default)]
    job: Option<String>,
    #[serde(default)]
    scenario: Option<String>,
    #[serde(default = "request_toml")]
    path: String,
    #[serde(default)]
    plan: Option<Vec<u16>>,
}

fn request_toml() -> String {
    "request.toml".into()
}

/// Why a `selfplan/view` query is refused (its error reply).
#[derive(Debug, thiserror::Error)]
pub enum ViewError {
    #[error("request: {0}")]
    Request(String),
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    #[error(transparent)]
    Search(#[from] SearchError),
}

fn bad(why: impl Into<String>) -> ViewError {
    ViewError::Request(why.into())
}

/// The page a `selfplan/view` payload asks for; `made` finds a job's plan.
pub fn view_page(
    bytes: &[u8],
    made: &dyn Fn(&str) -> Option<Arc<Made>>,
    allow_dir: &Path,
) -> Result<String, ViewError> {
    let r: ViewRequest = serde_json::from_slice(bytes).map_err(|e| {
        let why = e.to_string();
        bad(why
            .split(" at line ")
            .next()
            .unwrap_or_default()
            .to_string())
    })?;
    match (r.job, r.scenario, r.plan) {
        (Some(job), None, None) => {
            let m = made(&job).ok_or_else(|| {
                bad(format!(
                    "job {job}: no such job with a plan here (the service keeps the last \
                     {MADE_KEPT})"
                ))
            })?;
            let sim = m
                .recipe
                .build()
                .map_err(|e| bad(format!("job {job}: {e}")))?;
            let scene = scene_of(
                &sim,
                &m.inventory,
                &m.plan,
                &m.scenario,
                &format!("job {job}"),
            );
            Ok(page_html(&scene))
        }
        (None, Some(text), Some(plan)) => {
            let sc = Scenario::from_text_within(&text, allow_dir, &r.path)?;
            let inv = sc.inventory();
            let ids: Vec<ModuleId> = plan.iter().copied().map(ModuleId).collect();
            if let Some((i, id)) = ids.iter().enumerate().find(|(_, id)| !inv.contains(**id)) {
                return Err(bad(format!(
                    "plan[{i}] = {}: not a module id of the inventory",
                    id.get()
                )));
            }
            let sim = crate::run::prepared::build_sim(&sc)?;
            let scene = scene_of(&sim, inv, &ids, &sc.name, "a plan sent in");
            Ok(page_html(&scene))
        }
        _ => Err(bad(
            "selfplan/view needs \"job\" (a job of this service), or \"scenario\" and \"plan\"",
        )),
    }
}
