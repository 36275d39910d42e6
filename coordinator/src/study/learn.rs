//! The paper's Section VI, learning, as a library: mine the best plan of a set of searches for
//! repeated patterns of modules (Rabin-Karp, ranked by coverage and by the terrain steps they
//! sit at) and make the best of them macro modules of an augmented inventory; and the figures
//! `selfplan learn` reports of the searches before and after. Pure: the searches, files and
//! terminal are the binary's.

use crate::formats::library::EntryKind;
use crate::run::outcome::Outcome;
use crate::run::prepared::Prepared;
use selfplan_island::{Ranked, best_of, rank_patterns, repeated_patterns};
use selfplan_proto::{Exit, FIRST_MACRO_ID, Inventory, Macro, ModuleId};
use selfplan_sim::{Simulator, State};
use std::fmt::Write as _;

/// Why nothing could be learned.
#[derive(Debug, thiserror::Error)]
pub enum LearnError {
    /// No search produced a plan (exit 3).
    #[error("no search produced a plan")]
    NoPlan,
    /// The best plan repeats nothing worth a macro (exit 1: the goal, learning, not reached).
    #[error("the best plan repeats no pattern of {min}..={max} modules")]
    NoPattern { min: usize, max: usize },
}

impl LearnError {
    /// The exit code this error means.
    pub fn exit(&self) -> Exit {
        match self {
            LearnError::NoPlan => Exit::Internal,
            LearnError::NoPattern { .. } => Exit::NotReached,
        }
    }
}

/// What the best plan taught.
#[derive(Debug, Clone)]
pub struct Mined {
    /// The best plan's executed modules, macros expanded, and its fitness.
    pub executed: Vec<ModuleId>,
    pub fitness: f64,
    /// The seed (1-based, the outcome's index + 1) whose best plan that is.
    pub seed: u64,
    /// Every repeated pattern, best first.
    pub ranked: Vec<Ranked>,
    /// The new macro modules (the best `count` patterns), and the scenario's own with them.
    pub learned: Vec<Macro>,
    pub macros: Vec<Macro>,
}

/// Mines the best plan of `outcomes` (searches on `base`; ties to the earlier) for repeated
/// patterns of `min..=max` modules and makes the best `count` of them macro modules, numbered
/// after the inventory's own and named after the scenario.
pub fn mine(
    base: &Prepared,
    outcomes: &[Outcome],
    (min, max): (usize, usize),
    count: usize,
) -> Result<Mined, LearnError> {
    let (k, best) = best_of(
        outcomes
            .iter()
            .enumerate()
            .filter_map(|(k, o)| o.best.as_ref().map(|b| (k, b))),
    )
    .ok_or(LearnError::NoPlan)?;
    let executed = base
        .inv
        .expand(&best.plan[..(best.eval.executed as usize).min(best.plan.len())]);
    let features = step_features(&base.sim, base, &executed);
    let found = repeated_patterns(&executed, min, max);
    let ranked = rank_patterns(found, base.sc.steps.len(), |i| {
        features.get(i).copied().flatten()
    });
    let first_free = base
        .inv
        .macros()
        .map(|m| m.id.get() + 1)
        .max()
        .unwrap_or(FIRST_MACRO_ID + 1);
    let mut macros: Vec<Macro> = base.sc.macros().to_vec();
    let mut learned = Vec::new();
    for (k, r) in ranked.iter().take(count).enumerate() {
        let m = Macro {
            id: ModuleId(first_free + k as u16),
            name: format!("learned-{}-{}", base.sc.name, k + 1),
            modules: r.pattern.genes.clone(),
        };
        learned.push(m.clone());
        macros.push(m);
    }
    if learned.is_empty() {
        return Err(LearnError::NoPattern { min, max });
    }
    Ok(Mined {
        executed,
        fitness: best.eval.fitness,
        seed: k as u64 + 1,
        ranked,
        learned,
        macros,
    })
}

/// How far a limb's tip may end from where it stood, relative to the body, for a pattern to
/// count as a gait cycle, metres (and the body's turn, radians).
pub const CYCLE_TOLERANCE: f64 = 1e-6;

/// What a mined pattern is: a gait cycle ([`EntryKind::Gait`]) if, run where it first occurs in
/// `executed` (a plan of primitive modules that runs on `sim`), it returns every limb to its
/// contact and its tip to where it stood relative to the body (within [`CYCLE_TOLERANCE`], the
/// body not turned) while the body moves; any other pattern is a macro.
pub fn classify_pattern(sim: &Simulator, executed: &[ModuleId], pattern: &Ranked) -> EntryKind {
    let len = pattern.pattern.genes.len();
    let Some(&at) = pattern.pattern.positions.first() else {
        return EntryKind::Macro;
    };
    let end = at + len;
    if len == 0 || end > executed.len() {
        return EntryKind::Macro;
    }
    let mut before = (at == 0).then(|| sim.start().clone());
    let mut after = None;
    let out = sim.run(&executed[..end], |i, st| {
        if i + 1 == at {
            before = Some(st.clone());
        }
        if i + 1 == end {
            after = Some(st.clone());
        }
    });
    if out.evaluation.stop.is_some() || (out.evaluation.executed as usize) < end {
        return EntryKind::Macro;
    }
    match (before, after) {
        (Some(a), Some(b)) if is_cycle(&a, &b) => EntryKind::Gait,
        _ => EntryKind::Macro,
    }
}

/// Whether `b` stands as `a` did, relative to its body, with the body moved and not turned.
fn is_cycle(a: &State, b: &State) -> bool {
    if a.body_rot.angle_to(&b.body_rot) > CYCLE_TOLERANCE
        || (b.body_pos - a.body_pos).norm() <= CYCLE_TOLERANCE
        || a.limbs.len() != b.limbs.len()
    {
        return false;
    }
    let relative = |s: &State, tip| s.body_rot.inverse() * (tip - s.body_pos);
    a.limbs.iter().zip(&b.limbs).all(|(x, y)| {
        x.contact == y.contact
            && (relative(a, x.tip) - relative(b, y.tip)).norm() <= CYCLE_TOLERANCE
    })
}

/// Whether a search's best plan reached the goal executing the module `id` (a macro of its
/// inventory): what a library counts as the entry having helped.
pub fn helped_by(o: &Outcome, id: ModuleId) -> bool {
    o.best.as_ref().is_some_and(|b| {
        b.eval.reached && b.plan[..(b.eval.executed as usize).min(b.plan.len())].contains(&id)
    })
}

/// The step of the terrain the robot is at after `i` modules of `plan`: the last riser the
/// front of its body has passed (`None` before the first).
pub fn step_features(sim: &Simulator, p: &Prepared, plan: &[ModuleId]) -> Vec<Option<usize>> {
    let front = p.sc.robot.body.length / 2.0;
    let step = |x: f64| {
        p.sc.steps
            .iter()
            .filter(|s| s.at <= x + front)
            .count()
            .checked_sub(1)
    };
    let mut at = Vec::with_capacity(plan.len());
    at.push(step(sim.start().body_pos.x));
    sim.run(plan, |_, st| at.push(step(st.body_pos.x)));
    at
}

/// The header of [`summary_row`]'s CSV.
pub const SUMMARY_HEADER: &str = "variant,seed,reached,generations_to_success,evaluations_to_success,final_fitness,executed_primitive_modules";

/// One row of a learning study's summary: a search's first success and its best plan's
/// fitness and executed length in primitive modules (macros expanded by `inv`).
pub fn summary_row(csv: &mut String, variant: &str, seed: usize, o: &Outcome, inv: &Inventory) {
    let (g, e) = o
        .first_success
        .map_or((String::new(), String::new()), |(g, e)| {
            (g.to_string(), e.to_string())
        });
    let (fitness, length) = o.best.as_ref().map_or((f64::NAN, 0), |b| {
        let prefix = &b.plan[..(b.eval.executed as usize).min(b.plan.len())];
        (b.eval.fitness, inv.expand(prefix).len())
    });
    let _ = writeln!(
        csv,
        "{variant},{seed},{},{g},{e},{fitness},{length}",
        o.first_success.is_some()
    );
}

/// The median (the mean of the middle two for an even count); NaN for none.
fn median_or_nan(v: &[f64]) -> f64 {
    crate::study::stats::median(v).unwrap_or(f64::NAN)
}

/// A line of the report: how many searches reached the goal, the medians to the first success
/// and of the final fitness.
pub fn report(variant: &str, outcomes: &[Outcome]) -> String {
    let ok: Vec<&(u64, u64)> = outcomes
        .iter()
        .filter_map(|o| o.first_success.as_ref())
        .collect();
    let gens: Vec<f64> = ok.iter().map(|x| x.0 as f64).collect();
    let evals: Vec<f64> = ok.iter().map(|x| x.1 as f64).collect();
    let fit: Vec<f64> = outcomes
        .iter()
        .filter_map(|o| o.best.as_ref().map(|b| b.eval.fitness))
        .collect();
    let show = |x: f64| {
        if x.is_nan() {
            "-".to_string()
        } else {
            format!("{x:.0}")
        }
    };
    format!(
        "{variant}: {}/{} seeds reached the goal; median to the first success {} generations, {} evaluations; median final fitness {:.3}",
        ok.len(),
        outcomes.len(),
        show(median_or_nan(&gens)),
        show(median_or_nan(&evals)),
        median_or_nan(&fit)
    )
}

/// Median, min and max of the best fitness over runs at each generation (1-based); a run that
/// stopped early keeps its last value (its best does not change after the goal).
pub fn band_points(outcomes: &[Outcome]) -> Vec<(f64, f64, f64, f64)> {
    let len = outcomes.iter().map(|o| o.history.len()).max().unwrap_or(0);
    (0..len)
        .map(|g| {
            let mut v: Vec<f64> = outcomes
                .iter()
                .filter_map(|o| o.history.get(g).or(o.history.last()).copied())
                .filter(|x| x.is_finite())
                .collect();
            v.sort_by(f64::total_cmp);
            let med = median_or_nan(&v);
            let lo = v.first().copied().unwrap_or(f64::NAN);
            let hi = v.last().copied().unwrap_or(f64::NAN);
            ((g + 1) as f64, med, lo, hi)
        })
        .filter(|p| p.1.is_finite())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use selfplan_island::{Member, StopReason};
    use selfplan_proto::Evaluation;

    fn outcome(history: Vec<f64>, first: Option<(u64, u64)>, fitness: f64) -> Outcome {
        Outcome {
            islands: 1,
            history,
            improvements: Vec::new(),
            first_success: first,
            best: Some(Member {
                plan: vec![ModuleId(1)],
                eval: Evaluation {
                    fitness,
                    executed: 1,
                    reached: first.is_some(),
                    energy: 0.0,
                    distance: 0.0,
                    stop: None,
                },
            }),
            best_island: Some(0),
            reason: StopReason::Goal,
            generations: 1,
            evaluations: 1,
            simulations: 1,
            modules: 1,
            mode: "in-process".into(),
            workers: 0,
            run: None,
            faults: None,
            incremental: Default::default(),
            first_generation: None,
            decided: None,
        }
    }

    #[test]
    fn the_report_gives_medians_and_dashes_for_none() {
        let runs = [
            outcome(vec![1.0, 3.0], Some((2, 20)), 3.0),
            outcome(vec![2.0], None, 2.0),
            outcome(vec![1.0, 2.0, 5.0], Some((4, 40)), 5.0),
        ];
        assert_eq!(
            report("before", &runs),
            "before: 2/3 seeds reached the goal; median to the first success 3 generations, 30 evaluations; median final fitness 3.000"
        );
        assert!(report("none", &[outcome(vec![], None, 1.0)]).contains("success - generations"));
        // A run that stopped early keeps its last value.
        assert_eq!(
            band_points(&runs),
            vec![
                (1.0, 1.0, 1.0, 2.0),
                (2.0, 2.0, 2.0, 3.0),
                (3.0, 3.0, 2.0, 5.0)
            ]
        );
    }

    fn walk() -> Prepared {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/walk-24in.toml");
        let sc = crate::formats::scenario::Scenario::load(std::path::Path::new(path))
            .expect("the shipped scenario");
        crate::run::prepared::prepare(sc).expect("prepared")
    }

    fn ranked(genes: &[u16], positions: Vec<usize>) -> Ranked {
        Ranked {
            pattern: selfplan_island::Pattern {
                genes: genes.iter().copied().map(ModuleId).collect(),
                positions,
            },
            features: 0,
            score: 0.0,
        }
    }

    #[test]
    fn a_crawl_cycle_is_a_gait_and_a_lone_body_move_is_a_macro() {
        let p = walk();
        // The crawl gait of issue 26: it walks the 24 in, each cycle back to its stance.
        let cycle = [1, 401, 301, 2, 201, 101, 1];
        let plan: Vec<ModuleId> = cycle.iter().chain(&cycle).copied().map(ModuleId).collect();
        assert_eq!(p.sim.evaluate(&plan).executed as usize, plan.len());
        assert_eq!(
            classify_pattern(&p.sim, &plan, &ranked(&cycle, vec![0, 7])),
            EntryKind::Gait
        );
        // Found the second time only: the same answer from where it stands.
        assert_eq!(
            classify_pattern(&p.sim, &plan, &ranked(&cycle, vec![7])),
            EntryKind::Gait
        );
        // Half a cycle leaves the feet elsewhere relative to the body.
        assert_eq!(
            classify_pattern(&p.sim, &plan, &ranked(&cycle[..3], vec![0])),
            EntryKind::Macro
        );
        // A pattern past the plan's end, or never placed, is no gait.
        assert_eq!(
            classify_pattern(&p.sim, &plan, &ranked(&cycle, vec![9])),
            EntryKind::Macro
        );
        assert_eq!(
            classify_pattern(&p.sim, &plan, &ranked(&cycle, vec![])),
            EntryKind::Macro
        );
    }

    #[test]
    fn a_macro_helped_only_a_search_that_reached_the_goal_executing_it() {
        let id = ModuleId(FIRST_MACRO_ID + 1);
        let mut o = outcome(vec![1.0], Some((1, 10)), 100.0);
        assert!(!helped_by(&o, id), "not in the plan");
        let b = o.best.as_mut().expect("best");
        b.plan = vec![ModuleId(1), id];
        b.eval.executed = 1;
        assert!(!helped_by(&o, id), "in the plan but not executed");
        o.best.as_mut().expect("best").eval.executed = 2;
        assert!(helped_by(&o, id));
        o.best.as_mut().expect("best").eval.reached = false;
        assert!(!helped_by(&o, id), "executed but short of the goal");
    }
}
