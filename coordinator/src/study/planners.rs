//! The planners `compare` measures the island GA against, on the same simulator, reduced
//! inventory and evaluation budget: uniformly random plans, random-mutation hill climbing with
//! restarts (Juels & Wattenberg), beam search over module sequences with the simulator as
//! the transition function, and stability-aware best-first search with backtracking. Pure: no I/O, no clock; the same seed gives the same bits.
//!
//! What a budget counts: for `random` and `rmhc` one evaluation is one plan simulated (from
//! the longest prefix the shared state store holds, as the GA's are); for `beam` one
//! evaluation is one module appended to a kept state and simulated (for `best-first` too). Every planner also counts
//! the modules the simulator applied (a macro counts its constituents), the work itself.

use crate::ThreadedEvaluator;
use crate::search::evaluate::map_in_order;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use selfplan_island::ops::random_plan;
use selfplan_island::{BatchEvaluator, GaParams, Member, Purpose, derive_rng};
use selfplan_proto::{Evaluation, ModuleId, Plan};
use selfplan_sim::{Resume, Simulator, State};
use std::sync::atomic::{AtomicBool, Ordering};

/// What a planner run found and spent.
#[derive(Clone, Debug, PartialEq)]
pub struct PlannerRun {
    /// Evaluations spent (see the module's note on what one is).
    pub evaluations: u64,
    /// Modules the simulator applied.
    pub modules: u64,
    /// (evaluations, modules) when a plan first reached the goal: counted to the end of the
    /// batch (or beam level) that found it.
    pub first_success: Option<(u64, u64)>,
    /// The fittest plan seen (the first of equals).
    pub best: Option<Member>,
}

/// Counts what a run spends and keeps the best plan.
#[derive(Debug, Default)]
struct Tally {
    evaluations: u64,
    modules: u64,
    first_success: Option<(u64, u64)>,
    best: Option<Member>,
}

impl Tally {
    fn see(&mut self, plan: &[ModuleId], eval: &Evaluation) {
        if self
            .best
            .as_ref()
            .is_none_or(|b| eval.fitness > b.eval.fitness)
        {
            self.best = Some(Member {
                plan: plan.to_vec(),
                eval: eval.clone(),
            });
        }
    }

    /// Closes a batch of `n` evaluations that applied `modules`; `reached` if one reached the goal.
    fn spend(&mut self, n: u64, modules: u64, reached: bool) {
        self.evaluations += n;
        self.modules += modules;
        if reached && self.first_success.is_none() {
            self.first_success = Some((self.evaluations, self.modules));
        }
    }

    /// Spends a batch of expanded children: cut to what is left of `budget`, each seen, their
    /// evaluations and modules counted; returns the nodes.
    fn spend_children(&mut self, mut children: Vec<(Node, u64)>, budget: u64) -> Vec<Node> {
        children.truncate(budget.saturating_sub(self.evaluations) as usize);
        let modules: u64 = children.iter().map(|(_, m)| m).sum();
        let mut reached = false;
        for (c, _) in &children {
            self.see(&c.plan, &c.eval);
            reached |= c.eval.reached;
        }
        self.spend(children.len() as u64, modules, reached);
        children.into_iter().map(|(c, _)| c).collect()
    }

    fn done(&self, budget: u64) -> bool {
        self.first_success.is_some() || self.evaluations >= budget
    }

    fn finish(self) -> PlannerRun {
        PlannerRun {
            evaluations: self.evaluations,
            modules: self.modules,
            first_success: self.first_success,
            best: self.best,
        }
    }
}

/// Evaluates `plans` on `ev`, returning their evaluations and the modules they applied.
fn evaluate(ev: &mut ThreadedEvaluator<'_>, plans: &[Plan]) -> (Vec<Evaluation>, u64) {
    let before = ev.figures().modules_applied;
    let evals = ev.evaluate_batch(plans);
    (evals, ev.figures().modules_applied - before)
}

/// Plans evaluated together by `random` (one batch; the threads split it).
pub const RANDOM_BATCH: usize = 64;

/// Uniformly random plans, lengths drawn as the GA's initial population's (`ga.init_min_length`
/// to `ga.init_max_length`), until the budget is spent, one reaches the goal, or `stop` is
/// raised (looked at every batch).
pub fn random_search(
    genes: &[ModuleId],
    ga: &GaParams,
    budget: u64,
    seed: u64,
    ev: &mut ThreadedEvaluator<'_>,
    stop: &AtomicBool,
) -> PlannerRun {
    let mut rng = derive_rng(seed, 0, Purpose::Baseline);
    let mut t = Tally::default();
    while !t.done(budget) && !genes.is_empty() && !stop.load(Ordering::Relaxed) {
        let n = (budget - t.evaluations).min(RANDOM_BATCH as u64) as usize;
        let plans: Vec<Plan> = (0..n)
            .map(|_| random_plan(genes, ga.init_min_length, ga.init_max_length, &mut rng))
            .collect();
        let (evals, modules) = evaluate(ev, &plans);
        for (p, e) in plans.iter().zip(&evals) {
            t.see(p, e);
        }
        t.spend(n as u64, modules, evals.iter().any(|e| e.reached));
    }
    t.finish()
}

/// Random-mutation hill climbing settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RmhcParams {
    /// Independent climbers (each its own plan and random stream), stepped together so one
    /// batch uses every thread.
    pub climbers: usize,
    /// Steps without a strictly fitter plan after which a climber starts again from a random plan.
    pub restart_after: u64,
}

impl Default for RmhcParams {
    fn default() -> Self {
        RmhcParams {
            climbers: 8,
            restart_after: 400,
        }
    }
}

/// Whether a climber moves to `child` from `current`: when it is at least as fit (so it can
/// drift across plateaus, as Juels & Wattenberg's climber does).
pub fn rmhc_accepts(current: &Evaluation, child: &Evaluation) -> bool {
    child.fitness >= current.fitness
}

/// One climber's step: the island's climbers' own ([`selfplan_island::climb_child`]), so the
/// baseline and the `rmhc` islands climb alike.
pub use selfplan_island::climb_child as rmhc_child;

/// Random-mutation hill climbing with restarts: `params.climbers` climbers, each from a random
/// plan (as the GA's initial ones), stepping by [`rmhc_child`] and accepting by
/// [`rmhc_accepts`], restarting after `params.restart_after` steps without a strict gain; until
/// the budget is spent, one reaches the goal, or `stop` is raised (looked at every step).
pub fn rmhc(
    genes: &[ModuleId],
    ga: &GaParams,
    params: &RmhcParams,
    budget: u64,
    seed: u64,
    ev: &mut ThreadedEvaluator<'_>,
    stop: &AtomicBool,
) -> PlannerRun {
    let climbers = params.climbers.max(1);
    let mut rngs: Vec<ChaCha8Rng> = (0..climbers)
        .map(|c| derive_rng(seed, c as u32, Purpose::Baseline))
        .collect();
    let mut t = Tally::default();
    if genes.is_empty() {
        return t.finish();
    }
    let fresh =
        |rng: &mut ChaCha8Rng| random_plan(genes, ga.init_min_length, ga.init_max_length, rng);
    // The climbers' starting plans are their first evaluations.
    let mut current: Vec<Plan> = rngs.iter_mut().map(fresh).collect();
    let n = (budget.min(climbers as u64)) as usize;
    current.truncate(n);
    let (evals, modules) = evaluate(ev, &current);
    for (p, e) in current.iter().zip(&evals) {
        t.see(p, e);
    }
    t.spend(n as u64, modules, evals.iter().any(|e| e.reached));
    let mut scores = evals;
    let mut stall = vec![0u64; current.len()];
    while !t.done(budget) && !stop.load(Ordering::Relaxed) {
        let n = (budget - t.evaluations).min(current.len() as u64) as usize;
        let children: Vec<Plan> = (0..n)
            .map(|c| {
                if stall[c] >= params.restart_after {
                    fresh(&mut rngs[c])
                } else {
                    rmhc_child(&current[c], &scores[c], genes, ga, &mut rngs[c])
                }
            })
            .collect();
        let (evals, modules) = evaluate(ev, &children);
        for (c, (child, e)) in children.into_iter().zip(evals.iter()).enumerate() {
            t.see(&child, e);
            if stall[c] >= params.restart_after {
                stall[c] = 0;
                current[c] = child;
                scores[c] = e.clone();
                continue;
            }
            if e.fitness > scores[c].fitness {
                stall[c] = 0;
            } else {
                stall[c] += 1;
            }
            if rmhc_accepts(&scores[c], e) {
                current[c] = child;
                scores[c] = e.clone();
            }
        }
        t.spend(n as u64, modules, evals.iter().any(|e| e.reached));
    }
    t.finish()
}

/// Beam search settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BeamParams {
    /// States kept at each level.
    pub width: usize,
    /// Threads the expansions of a level are split over (the result does not depend on it).
    pub threads: usize,
}

impl Default for BeamParams {
    fn default() -> Self {
        BeamParams {
            width: 16,
            threads: 1,
        }
    }
}

/// A kept state of the beam: the plan that leads to it and its evaluation.
#[derive(Clone, Debug)]
pub struct Node {
    pub plan: Plan,
    pub eval: Evaluation,
    pub state: State,
}

/// One expansion of a level: every node's plan with one gene appended, simulated from the
/// node's state (one evaluation each); returns them in order (node by node, gene by gene) with
/// their modules applied.
pub fn expand(
    sim: &Simulator,
    nodes: &[Node],
    genes: &[ModuleId],
    threads: usize,
) -> Vec<(Node, u64)> {
    let work: Vec<(usize, ModuleId)> = (0..nodes.len())
        .flat_map(|i| genes.iter().map(move |&g| (i, g)))
        .collect();
    let one = |&(i, g): &(usize, ModuleId)| {
        let n = &nodes[i];
        let mut plan = n.plan.clone();
        plan.push(g);
        let from = Resume::After {
            genes: n.plan.len(),
            state: &n.state,
        };
        let (out, applied) = sim.run_from(from, &plan, &mut |_, _| {}, &mut |_, _| {});
        (
            Node {
                plan,
                eval: out.evaluation,
                state: out.state,
            },
            applied,
        )
    };
    map_in_order(&work, threads, one)
}

/// A state's key for spotting the same pose reached by other module orders: the body's
/// position and orientation and each limb's tip and contact, to a micrometre (and a
/// millionth of the quaternion's components).
fn pose_key(s: &State) -> Vec<i64> {
    let q = |x: f64| (x * 1e6).round() as i64;
    let r = s.body_rot.quaternion();
    let mut k = vec![
        q(s.body_pos.x),
        q(s.body_pos.y),
        q(s.body_pos.z),
        q(r.w),
        q(r.i),
        q(r.j),
        q(r.k),
        i64::from(s.holding),
        i64::from(s.video_on),
    ];
    for l in &s.limbs {
        k.extend([q(l.tip.x), q(l.tip.y), q(l.tip.z), i64::from(l.contact)]);
    }
    k
}

/// Keeps the `width` fittest children that executed their last gene (a child stopped by it is
/// a dead end): fitness descending, equals in the order of `tie` (a seeded shuffle, so seeds
/// give different beams where the fitness cannot tell), one per pose (the fittest way to
/// each, by [`pose_key`]).
pub fn prune(children: Vec<Node>, width: usize, tie: &mut ChaCha8Rng) -> Vec<Node> {
    let mut order: Vec<u64> = (0..children.len()).map(|_| tie.random()).collect();
    let mut alive: Vec<(u64, Node)> = children
        .into_iter()
        .zip(order.drain(..))
        .map(|(n, k)| (k, n))
        .filter(|(_, n)| n.eval.stop.is_none() && n.eval.executed as usize == n.plan.len())
        .collect();
    alive.sort_by(|(i, a), (j, b)| b.eval.fitness.total_cmp(&a.eval.fitness).then(i.cmp(j)));
    let mut seen = std::collections::HashSet::new();
    let mut out = Vec::with_capacity(width);
    for (_, n) in alive {
        if out.len() >= width {
            break;
        }
        if seen.insert(pose_key(&n.state)) {
            out.push(n);
        }
    }
    out
}

/// Beam search over module sequences: from the start pose, each level appends every gene of
/// the reduced inventory to every kept state and keeps the `width` fittest ([`prune`], ties by
/// `seed`); it stops at the goal, at the budget (a level is cut short so the budget is never
/// exceeded), at `ga.max_length` modules, when no child survives, or when `stop` is raised
/// (looked at every few nodes expanded: a level of a wide beam takes seconds).
pub fn beam(
    sim: &Simulator,
    genes: &[ModuleId],
    ga: &GaParams,
    params: &BeamParams,
    budget: u64,
    seed: u64,
    stop: &AtomicBool,
) -> PlannerRun {
    let mut tie = derive_rng(seed, 0, Purpose::Baseline);
    let mut t = Tally::default();
    let (start, _) = sim.run_from(Resume::Start, &[], &mut |_, _| {}, &mut |_, _| {});
    let mut nodes = vec![Node {
        plan: Vec::new(),
        eval: start.evaluation,
        state: start.state,
    }];
    let mut depth = 0;
    let stopped = || stop.load(Ordering::Relaxed);
    while !t.done(budget)
        && !nodes.is_empty()
        && depth < ga.max_length
        && !genes.is_empty()
        && !stopped()
    {
        // Only as many nodes as the budget can expand fully.
        let room = ((budget - t.evaluations) / genes.len() as u64).max(1) as usize;
        nodes.truncate(room);
        // Expanded a few nodes at a time (in order: the same children), so a stop is heard.
        let chunk = params.threads.max(1) * 4;
        let mut children = Vec::new();
        for part in nodes.chunks(chunk) {
            if stopped() {
                return t.finish();
            }
            children.extend(expand(sim, part, genes, params.threads));
        }
        nodes = prune(t.spend_children(children, budget), params.width, &mut tie);
        depth += 1;
    }
    t.finish()
}

/// Stability-aware best-first search settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BestFirstParams {
    /// Fitness per metre of stability margin (the centre of mass inside the support polygon
    /// at the last checked pose) added to a partial plan's priority; 0 orders by fitness alone.
    pub stability_weight: f64,
    /// Threads a node's expansions are split over (the result does not depend on it).
    pub threads: usize,
    /// Partial plans kept open at most (the least promising are dropped).
    pub max_open: usize,
}

impl Default for BestFirstParams {
    fn default() -> Self {
        BestFirstParams {
            stability_weight: 300.0,
            threads: 1,
            max_open: 20_000,
        }
    }
}

/// A partial plan's priority: its fitness (progress and energy) plus the stability weight
/// times its margin (a pose about to tip is expanded later).
fn priority(n: &Node, w: f64) -> f64 {
    let m = n.state.figures.com_margin_m;
    n.eval.fitness + if m.is_finite() { w * m } else { 0.0 }
}

/// Stability-aware best-first search over module sequences, with backtracking: the open set
/// holds partial plans (each with the state it leaves the robot in); the most promising one
/// ([`priority`]: progress, energy and stability margin; ties to the older, then by a seeded
/// draw) is expanded by every gene of the reduced inventory (one evaluation each, simulated
/// from its state), and every child that executed its last gene into a pose not seen before
/// joins the open set. When the best branch dead-ends, the next best anywhere in the tree is
/// expanded. Stops at the goal, at the budget (an expansion is cut short so the budget is
/// never exceeded), when nothing is open, or when `stop` is raised (looked at every expansion).
pub fn best_first(
    sim: &Simulator,
    genes: &[ModuleId],
    ga: &GaParams,
    params: &BestFirstParams,
    budget: u64,
    seed: u64,
    stop: &AtomicBool,
) -> PlannerRun {
    use std::collections::{BTreeMap, HashSet};
    let mut tie = derive_rng(seed, 0, Purpose::Baseline);
    let mut t = Tally::default();
    let (start, _) = sim.run_from(Resume::Start, &[], &mut |_, _| {}, &mut |_, _| {});
    // Keyed by (priority as ordered bits, age, draw): the last entry is expanded next.
    type Key = (i64, std::cmp::Reverse<u64>, u64);
    let key_of = |n: &Node, age: u64, draw: u64| -> Key {
        let p = priority(n, params.stability_weight);
        // Order-preserving map of a finite f64 to i64.
        let b = p.to_bits() as i64;
        let ordered = if b < 0 { b ^ i64::MAX } else { b };
        (ordered, std::cmp::Reverse(age), draw)
    };
    let mut open: BTreeMap<Key, Node> = BTreeMap::new();
    let mut seen = HashSet::new();
    let root = Node {
        plan: Vec::new(),
        eval: start.evaluation,
        state: start.state,
    };
    seen.insert(pose_key(&root.state));
    let mut age = 0u64;
    open.insert(key_of(&root, age, tie.random()), root);
    while !t.done(budget) && !genes.is_empty() && !stop.load(Ordering::Relaxed) {
        let Some((_, node)) = open.pop_last() else {
            break;
        };
        if node.plan.len() >= ga.max_length {
            continue;
        }
        let children = expand(sim, std::slice::from_ref(&node), genes, params.threads);
        for c in t.spend_children(children, budget) {
            if c.eval.stop.is_some() || c.eval.executed as usize != c.plan.len() {
                continue;
            }
            if seen.insert(pose_key(&c.state)) {
                age += 1;
                open.insert(key_of(&c, age, tie.random()), c);
            }
        }
        while open.len() > params.max_open.max(1) {
            open.pop_first();
        }
    }
    t.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ev(fitness: f64) -> Evaluation {
        Evaluation {
            fitness,
            executed: 3,
            reached: false,
            energy: 0.0,
            distance: 1.0,
            stop: None,
        }
    }

    #[test]
    fn a_climber_accepts_equal_and_fitter_plans_only() {
        assert!(rmhc_accepts(&ev(1.0), &ev(1.0)));
        assert!(rmhc_accepts(&ev(1.0), &ev(2.0)));
        assert!(!rmhc_accepts(&ev(1.0), &ev(0.999)));
    }

    #[test]
    fn a_climbers_child_differs_in_one_operator() {
        let genes: Vec<ModuleId> = [1, 2, 3].map(ModuleId).to_vec();
        let ga = GaParams::default();
        let plan: Plan = vec![ModuleId(1); 10];
        let mut rng = derive_rng(1, 0, Purpose::Baseline);
        for _ in 0..200 {
            let c = rmhc_child(&plan, &ev(0.0), &genes, &ga, &mut rng);
            let diff = c.len().abs_diff(plan.len());
            assert!(diff <= 1, "{c:?}");
            if diff == 0 {
                let changed = c.iter().zip(&plan).filter(|(a, b)| a != b).count();
                assert!(changed <= 1, "{c:?}");
            }
        }
    }

    #[test]
    fn the_tally_counts_to_the_first_success_and_stops_at_the_budget() {
        let mut t = Tally::default();
        t.see(&[ModuleId(1)], &ev(1.0));
        t.see(&[ModuleId(2)], &ev(1.0));
        assert_eq!(
            t.best.as_ref().unwrap().plan,
            vec![ModuleId(1)],
            "first of equals"
        );
        t.spend(10, 30, false);
        assert!(!t.done(20));
        t.spend(10, 25, true);
        t.spend(10, 25, true);
        assert_eq!(t.first_success, Some((20, 55)));
        assert!(t.done(1000));
        let mut t = Tally::default();
        t.spend(20, 1, false);
        assert!(t.done(20));
    }

    #[test]
    fn sites_are_drawn_where_the_ga_draws_them() {
        // With focus, a climber never changes a gene past the executed prefix and the module
        // that stopped it.
        let genes: Vec<ModuleId> = [7].map(ModuleId).to_vec();
        let ga = GaParams {
            insert_rate: 0.0,
            delete_rate: 0.0,
            focus: true,
            ..GaParams::default()
        };
        let plan: Plan = vec![ModuleId(1); 20];
        // A plan stopped by its fourth module (index 3) after three executed.
        let stopped = Evaluation {
            stop: Some(selfplan_proto::Stop {
                constraint: selfplan_proto::Constraint::StaticStability,
                module_index: 3,
                module: ModuleId(1),
                detail: String::new(),
            }),
            ..ev(0.0)
        };
        let mut rng = derive_rng(3, 0, Purpose::Baseline);
        for _ in 0..200 {
            let c = rmhc_child(&plan, &stopped, &genes, &ga, &mut rng);
            let at = c.iter().position(|g| *g == ModuleId(7));
            assert!(at.is_none_or(|a| a <= 3), "{at:?}");
        }
    }
}
