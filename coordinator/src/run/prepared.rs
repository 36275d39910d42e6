//! A scenario prepared for search ([`Prepared`]): its simulator, started where the robot
//! stands, and the reduced inventory the filter hierarchy leaves; the one check of a
//! re-planning's executed modules ([`prepare_replan`]); a library of learned gaits joined to
//! it ([`prepare_with_library`]).

use crate::decide::filters::apply_filters;
use crate::formats::library::{EntryKind, Library};
use crate::formats::scenario::Scenario;
use crate::run::error::SearchError;
use selfplan_proto::{FIRST_MACRO_ID, Inventory, Macro, ModuleId, Plan};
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
    /// old plan; `--library`: its gaits and macros).
    pub warm: Vec<Plan>,
    /// Macro modules a library added to the scenario's inventory (`plan --library`): the plan
    /// file spells them out as their primitive modules, so it verifies on the scenario alone.
    pub library: Vec<Macro>,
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
        library: Vec::new(),
    })
}

/// The most library entries a search takes (the best: most helped, then most found).
pub const LIBRARY_TAKEN: usize = 8;

/// What a library gave a search.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LibraryUse {
    /// The entries taken, by name, with the macro module each became.
    pub used: Vec<(String, Macro)>,
    /// The entries left out, by name, and why.
    pub skipped: Vec<(String, String)>,
}

/// [`prepare`] with the best [`LIBRARY_TAKEN`] entries of `lib` that suit `sc` (every module
/// left by its filter hierarchy; the most helped, then the most found, first) added to its
/// inventory as macro modules numbered after its own, and seeding the first populations: a gait
/// repeated to the longest random plan's length, a macro alone (the islands pad it).
pub fn prepare_with_library(
    sc: Scenario,
    lib: &Library,
) -> Result<(Prepared, LibraryUse), SearchError> {
    let base = prepare(sc)?;
    let mut order: Vec<usize> = (0..lib.entries.len()).collect();
    order.sort_by(|&a, &b| {
        let (x, y) = (&lib.entries[a], &lib.entries[b]);
        y.helped
            .cmp(&x.helped)
            .then(y.found.cmp(&x.found))
            .then(a.cmp(&b))
    });
    let mut next = base
        .inv
        .macros()
        .map(|m| m.id.get() + 1)
        .max()
        .unwrap_or(FIRST_MACRO_ID + 1);
    let mut usage = LibraryUse::default();
    let mut warm = Vec::new();
    let ga = base.sc.ga;
    for i in order {
        let e = &lib.entries[i];
        let modules = e.ids();
        if let Some(m) = modules.iter().find(|m| !base.genes.contains(m)) {
            usage.skipped.push((
                e.name.clone(),
                format!("module {m} is not in this scenario's reduced inventory"),
            ));
            continue;
        }
        if usage.used.len() >= LIBRARY_TAKEN {
            usage.skipped.push((
                e.name.clone(),
                format!("only the best {LIBRARY_TAKEN} are taken"),
            ));
            continue;
        }
        if next == u16::MAX {
            usage
                .skipped
                .push((e.name.clone(), "no free macro id".into()));
            continue;
        }
        let id = next;
        next += 1;
        let m = Macro {
            id: ModuleId(id),
            name: format!("library-{}", e.name),
            modules,
        };
        let reps = match e.kind {
            EntryKind::Gait => ga
                .init_max_length
                .max(ga.min_length)
                .min(ga.max_length)
                .max(1),
            EntryKind::Macro => 1,
        };
        warm.push(vec![m.id; reps]);
        usage.used.push((e.name.clone(), m));
    }
    if usage.used.is_empty() {
        return Ok((base, usage));
    }
    let library = usage.used.iter().map(|(_, m)| m.clone()).collect();
    let p = prepare_with_macros(base.sc, library, Vec::new(), warm, "--library")?;
    Ok((p, usage))
}

/// [`prepare_after`] with a library's macro modules (`library`, numbered after the scenario's
/// own) joined to `sc`'s inventory and kept in [`Prepared::library`]: what `plan --library`
/// chose, or what a checkpoint kept of it (`label` names where they came from in errors).
pub fn prepare_with_macros(
    mut sc: Scenario,
    library: Vec<Macro>,
    prefix: Vec<ModuleId>,
    warm: Vec<Plan>,
    label: &str,
) -> Result<Prepared, SearchError> {
    if !library.is_empty() {
        let mut macros = sc.macros().to_vec();
        macros.extend(library.iter().cloned());
        sc.set_macros(macros).map_err(|e| {
            bad(format!(
                "{label}: its library's macros do not fit {}: {e}",
                sc.path.display()
            ))
        })?;
    }
    let mut p = prepare_after(sc, prefix, warm)?;
    p.library = library;
    Ok(p)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::library::Origin;

    fn scenario(name: &str) -> Scenario {
        let path = format!("{}/../scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"));
        Scenario::load(std::path::Path::new(&path)).expect("the shipped scenario")
    }

    fn ids(v: &[u16]) -> Vec<ModuleId> {
        v.iter().copied().map(ModuleId).collect()
    }

    fn origin() -> Origin {
        Origin {
            scenario: "walk-24in".into(),
            sha256: "00".into(),
            seed: 1,
            fitness: 108.5,
        }
    }

    #[test]
    fn a_library_joins_the_inventory_best_first_and_seeds_the_populations() {
        let sc = scenario("step-5in");
        let plain = prepare(sc.clone()).expect("prepared");
        let mut lib = Library::new();
        lib.add_found(
            "crawl",
            EntryKind::Gait,
            &ids(&[1, 401, 301, 2, 201, 101]),
            origin(),
        );
        lib.add_found("shift", EntryKind::Macro, &ids(&[201, 101]), origin());
        // A module the step's filters remove (the manipulator's, say) keeps an entry out.
        let removed = Inventory::paper()
            .ids()
            .into_iter()
            .find(|m| !plain.genes.contains(m))
            .expect("the filters remove a module");
        lib.add_found("odd", EntryKind::Macro, &[ModuleId(1), removed], origin());
        lib.record_use(&ids(&[201, 101]), 4, 3);
        let (p, usage) = prepare_with_library(sc, &lib).expect("prepared");
        let names: Vec<&str> = usage.used.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ["shift", "crawl"], "the most helped first");
        assert_eq!(usage.skipped.len(), 1);
        assert_eq!(usage.skipped[0].0, "odd");
        assert!(usage.skipped[0].1.contains(&removed.to_string()));
        // Each entry a macro module numbered after the scenario's own, in the genes.
        for (_, m) in &usage.used {
            assert!(m.id.get() > FIRST_MACRO_ID);
            assert!(p.genes.contains(&m.id), "{} in the genes", m.id);
            assert_eq!(p.inv.expand(&[m.id]), m.modules);
        }
        assert_eq!(p.library.len(), 2);
        // The gait repeated to a first plan's length, the macro alone.
        let (shift, crawl) = (usage.used[0].1.id, usage.used[1].1.id);
        assert!(p.warm.contains(&vec![shift]));
        let gait = p
            .warm
            .iter()
            .find(|w| w[0] == crawl)
            .expect("the gait seeds");
        assert!(gait.len() > 1 && gait.iter().all(|&g| g == crawl));
        // The rest of the scenario is unchanged.
        assert_eq!(p.sim.start(), plain.sim.start());
        assert!(plain.genes.iter().all(|g| p.genes.contains(g)));
    }

    #[test]
    fn an_empty_or_unsuited_library_changes_nothing() {
        let sc = scenario("walk-24in");
        let plain = prepare(sc.clone()).expect("prepared");
        let (p, usage) = prepare_with_library(sc.clone(), &Library::new()).expect("prepared");
        assert!(usage.used.is_empty() && p.library.is_empty() && p.warm.is_empty());
        assert_eq!(p.genes, plain.genes);
        let mut lib = Library::new();
        let genes = &plain.genes;
        for k in 0..LIBRARY_TAKEN + 2 {
            let modules = [
                genes[0],
                genes[k % genes.len()],
                genes[(k + 1) % genes.len()],
            ];
            lib.add_found(&format!("m{k}"), EntryKind::Macro, &modules, origin());
        }
        let (p, usage) = prepare_with_library(sc, &lib).expect("prepared");
        assert_eq!(usage.used.len(), LIBRARY_TAKEN, "{:?}", usage.skipped);
        assert!(
            usage
                .skipped
                .iter()
                .any(|(_, why)| why.contains("only the best"))
        );
        assert_eq!(p.library.len(), LIBRARY_TAKEN);
    }
}
