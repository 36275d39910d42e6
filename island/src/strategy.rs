//! How an island searches (scenario `[islands] strategies`): the GA, random-mutation hill
//! climbing, a memetic GA (the GA plus hill climbing on its elite where its plan stops) or the
//! gait search (periodic crawl gaits, changed a phrase at a time where they stop). Every
//! strategy breeds a batch of plans per generation from the same streams and takes their
//! evaluations by position, so the outcome is independent of who evaluates them and in which
//! order, as the GA's is. The operators here are pure: the generator of crawl gaits
//! ([`gait_plan`]), the climber's one-operator step ([`climb_child`]) and the gait search's
//! phrase edit ([`gait_child`]).

use crate::ops::{delete_gene, draw_site, insert_gene, mutate};
use crate::params::GaParams;
use rand::Rng;
use rand::seq::SliceRandom as _;
use selfplan_proto::{Evaluation, ModuleId, Plan};
use serde::{Deserialize, Serialize};

/// An island's strategy.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Strategy {
    /// The GA: tournaments, crossover, mutation, insertion, deletion, elitism, restarts.
    #[default]
    Ga,
    /// Random-mutation hill climbing: each member a climber that takes its child (one operator
    /// of the GA's, at the GA's sites) when it is at least as fit, and starts again from a random
    /// plan after `ga.climb_restart_after` steps without a gain.
    Rmhc,
    /// The GA with a quarter of each generation bred by hill climbing on its fittest member at
    /// sites near where that plan stops.
    Memetic,
    /// The gait search: climbers started from periodic crawl gaits ([`gait_plan`]) with random
    /// parameters, stepping by phrase edits where the plan stops ([`gait_child`]).
    Gait,
}

impl Strategy {
    /// Every strategy, in the order the names are documented.
    pub const ALL: [Strategy; 4] = [
        Strategy::Ga,
        Strategy::Rmhc,
        Strategy::Memetic,
        Strategy::Gait,
    ];

    /// The name a scenario gives it.
    pub fn name(self) -> &'static str {
        match self {
            Strategy::Ga => "ga",
            Strategy::Rmhc => "rmhc",
            Strategy::Memetic => "memetic",
            Strategy::Gait => "gait",
        }
    }

    /// The strategy of `name`, if it is one.
    pub fn of_name(name: &str) -> Option<Strategy> {
        Strategy::ALL.into_iter().find(|s| s.name() == name)
    }

    /// Whether its members are climbers (one child each, taken when at least as fit).
    pub fn climbs(self) -> bool {
        matches!(self, Strategy::Rmhc | Strategy::Gait)
    }
}

/// The islands' strategies when a scenario names none, chosen by measurement on the 5 in step
/// (BENCHMARKS.md, "Strategies": median evaluations to the goal over seeds 1-5, 18,332 against
/// the GA's 66,432 on every island).
pub const DEFAULT_STRATEGIES: &[Strategy] = &[
    Strategy::Ga,
    Strategy::Gait,
    Strategy::Memetic,
    Strategy::Memetic,
];

/// The strategy of island `id` among `strategies`, cycled when shorter; the GA when empty.
pub fn strategy_of(strategies: &[Strategy], id: u32) -> Strategy {
    if strategies.is_empty() {
        return Strategy::Ga;
    }
    strategies[id as usize % strategies.len()]
}

/// The last position worth changing in a plan evaluated as `eval`: the module that stopped it
/// (or its length when nothing did) with `ga.focus`, else the plan's length.
pub fn active_end(plan: &[ModuleId], eval: &Evaluation, ga: &GaParams) -> usize {
    if !ga.focus {
        return plan.len();
    }
    match &eval.stop {
        Some(s) => (s.module_index as usize).min(plan.len()),
        None => plan.len(),
    }
}

/// A climber's step: a copy of `plan` changed by one of the GA's operators, drawn in the
/// proportions of their rates (mutation, insertion, deletion; mutation when none can apply),
/// at sites drawn as the GA draws them (in the executed prefix and the module that stopped it
/// when `ga.focus`, near its end by `ga.tail_mean`).
pub fn climb_child(
    plan: &[ModuleId],
    eval: &Evaluation,
    genes: &[ModuleId],
    ga: &GaParams,
    rng: &mut impl Rng,
) -> Plan {
    let mut child = plan.to_vec();
    let last = active_end(plan, eval, ga);
    let total = ga.mutation_rate + ga.insert_rate + ga.delete_rate;
    let u = if total > 0.0 {
        rng.random_range(0.0..total)
    } else {
        0.0
    };
    let changed = if u < ga.insert_rate {
        insert_gene(&mut child, last, ga.tail_mean, genes, ga.max_length, rng)
    } else if u < ga.insert_rate + ga.delete_rate {
        delete_gene(&mut child, last, ga.tail_mean, ga.min_length, rng)
    } else {
        None
    };
    if changed.is_none() {
        mutate(&mut child, last, ga.tail_mean, genes, rng);
    }
    child
}

/// The module numbers the gait generator composes (the paper's Table 1).
const BODY_FORWARD: u16 = 1;
const BODY_BACK: u16 = 2;
const BODY_UP: u16 = 5;
/// The body moves a phrase may be: ±x, ±z, ±pitch.
const BODY_MOVES: [u16; 6] = [1, 2, 5, 6, 13, 14];
/// A limb's modules: `limb * 100 + offset`.
const LIMB_FORWARD: u16 = 1;
const LIMB_UP: u16 = 5;
const LIMB_HOME: u16 = 10;

/// The parameters of a periodic crawl gait: the legs' order, the body's sway (forward moves
/// before the first half of the legs step, back moves between the halves, forward moves after),
/// the stride (steps per leg per cycle) and how far the body rises first.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Gait {
    /// Legs (limb numbers) in the order they step.
    pub order: Vec<u16>,
    /// Body forward moves before the first half of the legs step.
    pub lead: u8,
    /// Body back moves between the halves (the sway that keeps the centre of mass over the
    /// standing feet).
    pub sway: u8,
    /// Body forward moves after the second half.
    pub follow: u8,
    /// Steps of each leg per cycle.
    pub stride: u8,
    /// Body up moves before the first cycle (body height).
    pub raise: u8,
}

/// The legs `genes` can walk with: limbs with a forward step in the reduced inventory.
pub fn legs_of(genes: &[ModuleId]) -> Vec<u16> {
    (1..=6u16)
        .filter(|l| genes.contains(&ModuleId(l * 100 + LIMB_FORWARD)))
        .collect()
}

impl Gait {
    /// A gait with parameters drawn uniformly from their ranges (order: any permutation of
    /// `legs`; lead 1-2, sway 0-lead, follow 0-2 with at least one forward move net; stride 1-2;
    /// raise 0-3).
    pub fn random(legs: &[u16], rng: &mut impl Rng) -> Gait {
        let mut order = legs.to_vec();
        order.shuffle(rng);
        let lead = rng.random_range(1..=2u8);
        let sway = rng.random_range(0..=lead);
        let follow = rng.random_range(0..=2u8);
        Gait {
            order,
            lead,
            sway,
            follow,
            stride: rng.random_range(1..=2u8),
            raise: rng.random_range(0..=3u8),
        }
    }

    /// One cycle: `lead` body forward, the first half of the legs, `sway` body back, the second
    /// half, `follow` body forward; each leg steps `stride` times.
    pub fn cycle(&self) -> Plan {
        let half = self.order.len().div_ceil(2);
        let mut c = vec![ModuleId(BODY_FORWARD); usize::from(self.lead)];
        let legs = |c: &mut Plan, part: &[u16]| {
            for &l in part {
                c.extend(std::iter::repeat_n(
                    ModuleId(l * 100 + LIMB_FORWARD),
                    usize::from(self.stride),
                ));
            }
        };
        legs(&mut c, &self.order[..half]);
        c.extend(std::iter::repeat_n(
            ModuleId(BODY_BACK),
            usize::from(self.sway),
        ));
        legs(&mut c, &self.order[half..]);
        c.extend(std::iter::repeat_n(
            ModuleId(BODY_FORWARD),
            usize::from(self.follow),
        ));
        c
    }
}

/// The plan of `gait`: `raise` body up moves, then its cycle repeated until `len` modules (cut
/// at `len`). Modules not in `genes` are left out (a robot without body up moves walks at the
/// height it has).
pub fn gait_plan(gait: &Gait, genes: &[ModuleId], len: usize) -> Plan {
    let keep = |g: &ModuleId| genes.contains(g);
    let mut plan: Plan = std::iter::repeat_n(ModuleId(BODY_UP), usize::from(gait.raise))
        .filter(keep)
        .collect();
    let cycle: Plan = gait.cycle().into_iter().filter(keep).collect();
    if cycle.is_empty() {
        return plan;
    }
    while plan.len() < len {
        plan.extend_from_slice(&cycle);
    }
    plan.truncate(len.max(1));
    plan
}

/// A phrase the gait search puts where a plan stops: a gait cycle, one body move, one step or
/// home move of a leg, or a high stride (a leg raised `h` times, moved forward `k` times in the
/// air and put down at its home, the lift-over stride at a riser). Only modules of `genes`.
fn phrase(genes: &[ModuleId], legs: &[u16], rng: &mut impl Rng) -> Plan {
    let has = |id: u16| genes.contains(&ModuleId(id));
    let leg = legs[rng.random_range(0..legs.len())];
    let p: Plan = match rng.random_range(0..5u8) {
        0 => Gait::random(legs, rng).cycle(),
        1 => {
            let moves: Vec<u16> = BODY_MOVES.into_iter().filter(|&m| has(m)).collect();
            if moves.is_empty() {
                Vec::new()
            } else {
                vec![ModuleId(moves[rng.random_range(0..moves.len())])]
            }
        }
        2 => vec![ModuleId(leg * 100 + LIMB_FORWARD)],
        3 => vec![ModuleId(leg * 100 + LIMB_HOME)],
        _ => {
            let h = rng.random_range(1..=4usize);
            let k = rng.random_range(0..=2usize);
            let mut p = vec![ModuleId(leg * 100 + LIMB_UP); h];
            p.extend(std::iter::repeat_n(ModuleId(leg * 100 + LIMB_FORWARD), k));
            p.push(ModuleId(leg * 100 + LIMB_HOME));
            p
        }
    };
    p.into_iter().filter(|g| genes.contains(g)).collect()
}

/// The gait search's step: at a site drawn near where `plan` stops (as [`climb_child`] draws
/// it), a phrase inserted (half the time), a phrase in place of one to three modules (a third),
/// or one module removed; within `ga`'s length bounds. Without legs in `genes` it is
/// [`climb_child`].
pub fn gait_child(
    plan: &[ModuleId],
    eval: &Evaluation,
    genes: &[ModuleId],
    ga: &GaParams,
    rng: &mut impl Rng,
) -> Plan {
    let legs = legs_of(genes);
    if legs.is_empty() || plan.is_empty() {
        return climb_child(plan, eval, genes, ga, rng);
    }
    let last = active_end(plan, eval, ga).min(plan.len());
    let at = draw_site(last, ga.tail_mean.max(1.0), rng);
    let u = rng.random_range(0..6u8);
    let mut child = plan[..at].to_vec();
    if u < 5 {
        let p = phrase(genes, &legs, rng);
        let drop = if u < 3 {
            0
        } else {
            rng.random_range(1..=3usize)
        };
        child.extend(p);
        child.extend_from_slice(&plan[(at + drop).min(plan.len())..]);
    } else {
        child.extend_from_slice(&plan[(at + 1).min(plan.len())..]);
    }
    child.truncate(ga.max_length);
    if child.len() < ga.min_length || child.is_empty() {
        return climb_child(plan, eval, genes, ga, rng);
    }
    child
}

/// A fresh plan for a gait climber: a random crawl gait's plan ([`gait_plan`]) of a length drawn
/// as the GA's initial plans', or a random plan when `genes` have no legs.
pub fn fresh_gait_plan(genes: &[ModuleId], ga: &GaParams, rng: &mut impl Rng) -> Plan {
    let legs = legs_of(genes);
    let len = rng.random_range(ga.init_min_length..=ga.init_max_length.max(ga.init_min_length));
    if legs.is_empty() {
        return crate::ops::random_plan(genes, len, len, rng);
    }
    let plan = gait_plan(&Gait::random(&legs, rng), genes, len);
    if plan.len() < ga.min_length {
        return crate::ops::random_plan(genes, len, len, rng);
    }
    plan
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{Purpose, derive_rng};

    fn genes() -> Vec<ModuleId> {
        [1, 2, 5, 6, 13, 14, 101, 105, 106, 110, 201, 205, 206, 210]
            .into_iter()
            .chain([301, 305, 306, 310, 401, 405, 406, 410])
            .map(ModuleId)
            .collect()
    }

    #[test]
    fn names_round_trip_and_cycle_over_islands() {
        for s in Strategy::ALL {
            assert_eq!(Strategy::of_name(s.name()), Some(s));
        }
        assert_eq!(Strategy::of_name("annealing"), None);
        let mix = [Strategy::Gait, Strategy::Ga];
        assert_eq!(strategy_of(&mix, 0), Strategy::Gait);
        assert_eq!(strategy_of(&mix, 3), Strategy::Ga);
        assert_eq!(strategy_of(&[], 5), Strategy::Ga);
    }

    #[test]
    fn the_paper_crawl_is_a_gait() {
        // 001 401 301 002 201 101 001: the cycle that walks the 24 in.
        let g = Gait {
            order: vec![4, 3, 2, 1],
            lead: 1,
            sway: 1,
            follow: 1,
            stride: 1,
            raise: 0,
        };
        let ids: Vec<u16> = g.cycle().iter().map(|m| m.get()).collect();
        assert_eq!(ids, [1, 401, 301, 2, 201, 101, 1]);
        let plan = gait_plan(&g, &genes(), 20);
        assert_eq!(plan.len(), 20);
        assert_eq!(plan[7].get(), 1);
    }

    #[test]
    fn gait_plans_and_phrases_use_only_the_reduced_inventory() {
        let genes = genes();
        let ga = GaParams::default();
        let mut rng = derive_rng(5, 0, Purpose::Evolve);
        for _ in 0..200 {
            let p = fresh_gait_plan(&genes, &ga, &mut rng);
            assert!(p.iter().all(|g| genes.contains(g)), "{p:?}");
            assert!((ga.min_length..=ga.max_length).contains(&p.len()));
            let e = Evaluation {
                fitness: 1.0,
                executed: 5,
                reached: false,
                energy: 0.0,
                distance: 1.0,
                stop: None,
            };
            let c = gait_child(&p, &e, &genes, &ga, &mut rng);
            assert!(c.iter().all(|g| genes.contains(g)), "{c:?}");
            assert!((ga.min_length..=ga.max_length).contains(&c.len()));
        }
    }

    #[test]
    fn without_legs_the_gait_search_climbs_plainly() {
        let genes: Vec<ModuleId> = [1, 2].map(ModuleId).to_vec();
        let ga = GaParams::default();
        let mut rng = derive_rng(5, 0, Purpose::Evolve);
        let p = fresh_gait_plan(&genes, &ga, &mut rng);
        assert!(p.iter().all(|g| genes.contains(g)));
        assert!(legs_of(&genes).is_empty());
    }
}
