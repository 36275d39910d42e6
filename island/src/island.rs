//! One GA population (an island): breeding with elitism, batched evaluation by whoever holds the
//! simulator, best-so-far and stall tracking; the best-of reduction ([`best_of`]).

use crate::ops::{crossover, delete_gene, insert_gene, mutate, random_plan, tournament};
use crate::params::{GaError, GaParams};
use crate::rng::{Purpose, derive_rng};
use crate::strategy::{Strategy, climb_child, fresh_gait_plan, gait_child};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use selfplan_proto::{Evaluation, ModuleId, Plan};
use serde::{Deserialize, Serialize};

/// An evaluated plan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Member {
    pub plan: Plan,
    pub eval: Evaluation,
}

/// A plan of the coming generation; `known` when its evaluation follows from a parent's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct Pending {
    plan: Plan,
    known: Option<Evaluation>,
    /// The member whose first genes it keeps (the states of those are where it may resume).
    head: Option<usize>,
    /// A climber's fresh start: it replaces its climber whatever its fitness.
    fresh: bool,
}

/// A recorded improvement of the island's best plan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Improvement {
    pub generation: u64,
    pub evaluations: u64,
    pub old: Option<Member>,
    pub new: Member,
}

/// One population. Serialisable whole (its random streams at their positions), so a
/// checkpoint taken between generations continues exactly ([`Island::encode`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Island {
    id: u32,
    strategy: Strategy,
    params: GaParams,
    genes: Vec<ModuleId>,
    rng: ChaCha8Rng,
    members: Vec<Member>,
    pending: Vec<Pending>,
    generation: u64,
    evaluations: u64,
    simulations: u64,
    /// Modules simulated for the results it took (executed plus the one that stopped each).
    modules: u64,
    best: Option<Member>,
    stall: u64,
    improvements: Vec<Improvement>,
    /// The initial-population stream, also used by restarts.
    init: ChaCha8Rng,
    restarts: u64,
    /// Best fitness and stall since the last restart.
    lineage_best: f64,
    lineage_stall: u64,
    restarted_at: u64,
    /// Each climber's steps without a gain (climbing strategies).
    climb_stall: Vec<u64>,
}

impl Island {
    /// A new GA island with a random initial population drawn from `genes` (the reduced
    /// inventory).
    pub fn new(
        id: u32,
        master_seed: u64,
        params: GaParams,
        genes: Vec<ModuleId>,
    ) -> Result<Island, GaError> {
        Island::new_with(id, master_seed, params, genes, Strategy::Ga)
    }

    /// A new island of `strategy`: its initial population random plans drawn from `genes` (the
    /// reduced inventory), or crawl gaits' plans for the gait search.
    pub fn new_with(
        id: u32,
        master_seed: u64,
        params: GaParams,
        genes: Vec<ModuleId>,
        strategy: Strategy,
    ) -> Result<Island, GaError> {
        params.validate()?;
        if genes.is_empty() {
            return Err(GaError::NoGenes);
        }
        let mut init = derive_rng(master_seed, id, Purpose::Init);
        let pending = (0..params.population)
            .map(|_| Pending {
                plan: fresh_plan(strategy, &genes, &params, &mut init),
                known: None,
                head: None,
                fresh: true,
            })
            .collect();
        Ok(Island {
            id,
            strategy,
            params,
            genes,
            rng: derive_rng(master_seed, id, Purpose::Evolve),
            members: Vec::new(),
            pending,
            generation: 0,
            evaluations: 0,
            simulations: 0,
            modules: 0,
            best: None,
            stall: 0,
            improvements: Vec::new(),
            init,
            restarts: 0,
            lineage_best: f64::NEG_INFINITY,
            lineage_stall: 0,
            restarted_at: 0,
            climb_stall: Vec::new(),
        })
    }

    /// Seeds the first population with `warm` plans (re-planning: what is left of the old plan)
    /// beside the random ones: each warm plan as it is, then mutants of them (one to three
    /// changes each, a gene swapped, inserted or deleted anywhere in the plan), a quarter of the
    /// population in all; the rest stays random. Genes outside this island's inventory are
    /// swapped for genes of it and plans are cut or padded to the length bounds, so every seed
    /// is a plan the island could have bred. Mutants are drawn from the island's own stream for
    /// them (`Purpose::Warm`). Does nothing after the first generation or without warm plans.
    pub fn warm_start(&mut self, master_seed: u64, warm: &[Plan]) {
        let warm: Vec<&Plan> = warm.iter().filter(|w| !w.is_empty()).collect();
        if self.generation != 0 || warm.is_empty() || self.pending.is_empty() {
            return;
        }
        let p = self.params;
        let mut rng = derive_rng(master_seed, self.id, Purpose::Warm);
        let genes = &self.genes;
        let fit = |plan: &Plan, rng: &mut ChaCha8Rng| -> Plan {
            let mut plan: Plan = plan
                .iter()
                .map(|&g| {
                    if genes.contains(&g) {
                        g
                    } else {
                        genes[rng.random_range(0..genes.len())]
                    }
                })
                .collect();
            plan.truncate(p.max_length);
            while plan.len() < p.min_length {
                plan.push(genes[rng.random_range(0..genes.len())]);
            }
            plan
        };
        let warm: Vec<Plan> = warm.into_iter().map(|w| fit(w, &mut rng)).collect();
        let room = (p.population / 4).max(warm.len()).min(self.pending.len());
        for k in 0..room {
            let mut plan = warm[k % warm.len()].clone();
            if k >= warm.len() {
                for _ in 0..rng.random_range(1..=3) {
                    let last = plan.len().saturating_sub(1);
                    match rng.random_range(0..3) {
                        0 => {
                            mutate(&mut plan, last, 0.0, genes, &mut rng);
                        }
                        1 => {
                            insert_gene(&mut plan, last + 1, 0.0, genes, p.max_length, &mut rng);
                        }
                        _ => {
                            delete_gene(&mut plan, last, 0.0, p.min_length, &mut rng);
                        }
                    }
                }
            }
            self.pending[k] = Pending {
                plan,
                known: None,
                head: None,
                fresh: true,
            };
        }
    }

    /// This island's number.
    pub fn id(&self) -> u32 {
        self.id
    }

    /// How it searches.
    pub fn strategy(&self) -> Strategy {
        self.strategy
    }

    /// The settings.
    pub fn params(&self) -> &GaParams {
        &self.params
    }

    /// The genes mutation draws from.
    pub fn genes(&self) -> &[ModuleId] {
        &self.genes
    }

    /// Generations completed.
    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// Plans assessed (simulated, or known from a parent without simulating).
    pub fn evaluations(&self) -> u64 {
        self.evaluations
    }

    /// Plans actually simulated.
    pub fn simulations(&self) -> u64 {
        self.simulations
    }

    /// Modules simulated for the results it took: executed, plus the one that stopped each.
    pub fn modules(&self) -> u64 {
        self.modules
    }

    /// The best plan so far.
    pub fn best(&self) -> Option<&Member> {
        self.best.as_ref()
    }

    /// Generations since the best fitness last rose.
    pub fn stall(&self) -> u64 {
        self.stall
    }

    /// Every improvement of the best plan, in order.
    pub fn improvements(&self) -> &[Improvement] {
        &self.improvements
    }

    /// The current (evaluated) generation.
    pub fn members(&self) -> &[Member] {
        &self.members
    }

    /// The plans of the coming generation that need a simulation, in a fixed order.
    pub fn batch(&self) -> Vec<Plan> {
        self.pending
            .iter()
            .filter(|p| p.known.is_none())
            .map(|p| p.plan.clone())
            .collect()
    }

    /// For each plan of [`Island::batch`] (same order), the current member whose first genes it
    /// keeps: a worker that simulated that member can resume the plan from its states.
    pub fn batch_heads(&self) -> Vec<Option<&Plan>> {
        self.pending
            .iter()
            .filter(|p| p.known.is_none())
            .map(|p| p.head.and_then(|i| self.members.get(i)).map(|m| &m.plan))
            .collect()
    }

    /// Completes the coming generation with the evaluations of [`Island::batch`]'s plans (same
    /// order) and makes it current.
    pub fn complete(&mut self, results: Vec<Evaluation>) -> Result<(), GaError> {
        let expected = self.pending.iter().filter(|p| p.known.is_none()).count();
        if results.len() != expected {
            return Err(GaError::BatchSize {
                expected,
                got: results.len(),
            });
        }
        let mut results = results.into_iter();
        let pending = std::mem::take(&mut self.pending);
        let fresh_flags: Vec<bool> = pending.iter().map(|p| p.fresh).collect();
        self.evaluations += pending.len() as u64;
        self.simulations += expected as u64;
        let mut fresh = Vec::with_capacity(pending.len());
        for p in pending {
            let eval = match p.known {
                Some(e) => e,
                None => {
                    let e = results
                        .next()
                        .ok_or(GaError::BatchSize { expected, got: 0 })?;
                    self.modules += e.modules_simulated();
                    e
                }
            };
            fresh.push(Member { plan: p.plan, eval });
        }
        if self.strategy.climbs() {
            self.take_climbs(fresh, &fresh_flags);
        } else {
            // Elites of the previous generation stay; the fresh plans fill the rest.
            let mut next = self.elites();
            next.extend(fresh);
            next.truncate(self.params.population);
            self.members = next;
        }
        self.generation += 1;
        self.update_best();
        Ok(())
    }

    /// Climbers take their children: climber `i` moves to child `i` when it is at least as fit
    /// (or is a fresh start), and counts the steps since its last strict gain.
    fn take_climbs(&mut self, children: Vec<Member>, fresh: &[bool]) {
        if self.members.len() != children.len() {
            self.climb_stall = vec![0; children.len()];
            self.members = children;
            return;
        }
        self.climb_stall.resize(children.len(), 0);
        for (i, child) in children.into_iter().enumerate() {
            let current = &self.members[i];
            let gain = child.eval.fitness > current.eval.fitness;
            if fresh[i] || gain {
                self.climb_stall[i] = 0;
            } else {
                self.climb_stall[i] += 1;
            }
            if fresh[i] || child.eval.fitness >= current.eval.fitness {
                self.members[i] = child;
            }
        }
    }

    fn elites(&self) -> Vec<Member> {
        self.emigrants(self.params.elitism)
    }

    fn update_best(&mut self) {
        if self.top_improves() {
            self.record_best();
        } else {
            self.stall += 1;
        }
        let top = self.top().map_or(f64::NEG_INFINITY, |m| m.eval.fitness);
        if top > self.lineage_best + self.params.restart_min_gain
            || self.lineage_best == f64::NEG_INFINITY
        {
            self.lineage_best = top;
            self.lineage_stall = 0;
        } else {
            self.lineage_stall += 1;
        }
    }

    /// Whether the fittest member beats the best so far.
    fn top_improves(&self) -> bool {
        self.top().is_some_and(|top| {
            self.best
                .as_ref()
                .is_none_or(|b| top.eval.fitness > b.eval.fitness)
        })
    }

    /// Breeds the coming generation from the current one: tournament selection, crossover,
    /// mutation. The elites are kept by [`Island::complete`].
    pub fn breed(&mut self) {
        if self.strategy.climbs() {
            self.breed_climbers();
            return;
        }
        if self.params.restart_after > 0 && self.lineage_stall >= self.params.restart_after {
            self.restart();
            return;
        }
        let fitness: Vec<f64> = self.members.iter().map(|m| m.eval.fitness).collect();
        let want = self
            .params
            .population
            .saturating_sub(self.params.elitism.min(self.members.len()));
        let mut pending = Vec::with_capacity(want + 1);
        while pending.len() < want {
            let a = tournament(&fitness, self.params.tournament, &mut self.rng);
            let b = tournament(&fitness, self.params.tournament, &mut self.rng);
            let (pa, pb) = (&self.members[a], &self.members[b]);
            let (ra, rb) = (self.active(pa), self.active(pb));
            let (children, cuts) = if self.rng.random_bool(self.params.crossover_rate) {
                let x = crossover(
                    &pa.plan,
                    ra,
                    &pb.plan,
                    rb,
                    self.params.tail_mean,
                    self.params.bounds(),
                    &mut self.rng,
                );
                ([x.child_a, x.child_b], x.cuts)
            } else {
                ([pa.plan.clone(), pb.plan.clone()], None)
            };
            let heads = [
                (a, pa, cuts.map_or(pa.plan.len(), |c| c.0)),
                (b, pb, cuts.map_or(pb.plan.len(), |c| c.1)),
            ];
            for ((mut plan, (at, head, cut)), active) in
                children.into_iter().zip(heads).zip([ra, rb])
            {
                if pending.len() >= want {
                    break;
                }
                let mut kept = cut;
                // The child starts with the parent's first `cut` genes; its active part is at
                // most the parent's.
                let last = if self.params.focus {
                    active
                } else {
                    plan.len()
                };
                let p = self.params;
                let rng = &mut self.rng;
                let sites = [
                    rng.random_bool(p.mutation_rate)
                        .then(|| mutate(&mut plan, last, p.tail_mean, &self.genes, rng))
                        .flatten(),
                    rng.random_bool(p.insert_rate)
                        .then(|| {
                            insert_gene(
                                &mut plan,
                                last,
                                p.tail_mean,
                                &self.genes,
                                p.max_length,
                                rng,
                            )
                        })
                        .flatten(),
                    rng.random_bool(p.delete_rate)
                        .then(|| delete_gene(&mut plan, last, p.tail_mean, p.min_length, rng))
                        .flatten(),
                ];
                kept = sites.into_iter().flatten().fold(kept, usize::min);
                let known = inherited(head, kept);
                pending.push(Pending {
                    plan,
                    known,
                    head: (kept > 0).then_some(at),
                    fresh: false,
                });
            }
        }
        if self.strategy == Strategy::Memetic {
            self.climb_on_elite(&mut pending);
        }
        self.pending = pending;
    }

    /// The memetic GA's local search: the last quarter of `pending` (at least one plan) in
    /// place of the GA's children, each a climber's step ([`climb_child`]) from the fittest
    /// member, at sites near where it stops.
    fn climb_on_elite(&mut self, pending: &mut [Pending]) {
        let Some((top, _)) = best_of(self.members.iter().enumerate()) else {
            return;
        };
        let k = (pending.len() / 4).max(1).min(pending.len());
        let from = pending.len() - k;
        for slot in &mut pending[from..] {
            let m = &self.members[top];
            *slot = Pending {
                plan: climb_child(&m.plan, &m.eval, &self.genes, &self.params, &mut self.rng),
                known: None,
                head: Some(top),
                fresh: false,
            };
        }
    }

    /// A climbing strategy's next generation: one child per climber ([`climb_child`] or
    /// [`gait_child`]), or a fresh start for a climber `ga.climb_restart_after` steps without a
    /// gain.
    fn breed_climbers(&mut self) {
        let p = self.params;
        let mut pending = Vec::with_capacity(self.members.len());
        for (i, m) in self.members.iter().enumerate() {
            let stalled = p.climb_restart_after > 0
                && self
                    .climb_stall
                    .get(i)
                    .is_some_and(|&s| s >= p.climb_restart_after);
            pending.push(if stalled {
                Pending {
                    plan: fresh_plan(self.strategy, &self.genes, &p, &mut self.init),
                    known: None,
                    head: None,
                    fresh: true,
                }
            } else {
                let plan = match self.strategy {
                    Strategy::Gait => gait_child(&m.plan, &m.eval, &self.genes, &p, &mut self.rng),
                    _ => climb_child(&m.plan, &m.eval, &self.genes, &p, &mut self.rng),
                };
                Pending {
                    plan,
                    known: None,
                    head: Some(i),
                    fresh: false,
                }
            });
        }
        self.pending = pending;
    }

    /// Starts again from random plans: the coming generation is random and the current members
    /// are dropped (no elites survive), so the island leaves the local optimum it was stuck in.
    /// The best so far stays on record.
    fn restart(&mut self) {
        let p = self.params;
        self.members.clear();
        self.pending = (0..p.population)
            .map(|_| Pending {
                plan: fresh_plan(self.strategy, &self.genes, &p, &mut self.init),
                known: None,
                head: None,
                fresh: true,
            })
            .collect();
        self.lineage_best = f64::NEG_INFINITY;
        self.lineage_stall = 0;
        self.restarts += 1;
        self.restarted_at = self.generation;
    }

    /// How many times the island started again (see [`GaParams::restart_after`]).
    pub fn restarts(&self) -> u64 {
        self.restarts
    }

    /// The last position worth cutting or mutating in a member's plan (see [`GaParams::focus`]).
    fn active(&self, m: &Member) -> usize {
        crate::strategy::active_end(&m.plan, &m.eval, &self.params)
    }

    /// Checks a migrant as any received plan is checked (see [`selfplan_proto::check_plan`]): ids
    /// within this island's reduced inventory, length within bounds, finite fitness.
    pub fn check_migrant(&self, m: &Member) -> Result<(), selfplan_proto::Refusal> {
        let genes: Vec<u16> = m.plan.iter().map(|g| g.get()).collect();
        let header = selfplan_proto::PlanHeader::new(
            selfplan_proto::MessageKind::Migrant,
            0,
            0,
            self.generation,
            m.eval.fitness,
            m.eval.executed,
            &genes,
        );
        let rules = selfplan_proto::PlanRules::new(
            0,
            1,
            self.genes.clone(),
            self.params.min_length,
            self.params.max_length,
        );
        selfplan_proto::check_plan(
            &header,
            &genes,
            selfplan_proto::MessageKind::Migrant,
            &rules,
        )
    }

    /// The fitness of the worst current member (what a migrant must beat).
    pub fn worst_fitness(&self) -> Option<f64> {
        self.members.iter().map(|m| m.eval.fitness).reduce(f64::min)
    }

    /// Whether the island restarted recently and so takes no migrants (see [`Island::immigrate`]).
    pub fn in_restart_quarantine(&self) -> bool {
        self.restarts > 0 && self.generation < self.restarted_at + self.params.restart_after
    }

    /// Receives a migrant: it replaces the worst member if it is fitter. Returns whether it did.
    /// An island that restarted takes no migrants until its new lineage has had `restart_after`
    /// generations of its own (else its neighbours' local optimum would take it over at once).
    pub fn immigrate(&mut self, migrant: Member) -> bool {
        if self.in_restart_quarantine() {
            return false;
        }
        let worst = self
            .members
            .iter()
            .enumerate()
            .reduce(|a, b| {
                if b.1.eval.fitness < a.1.eval.fitness {
                    b
                } else {
                    a
                }
            })
            .map(|(i, m)| (i, m.eval.fitness));
        match worst {
            Some((i, f)) if migrant.eval.fitness > f => {
                self.members[i] = migrant;
                if let Some(s) = self.climb_stall.get_mut(i) {
                    *s = 0;
                }
                self.update_best_after_migration();
                true
            }
            _ => false,
        }
    }

    fn update_best_after_migration(&mut self) {
        if self.top_improves() {
            self.record_best();
        }
    }

    /// The fittest current member (ties go to the first).
    fn top(&self) -> Option<&Member> {
        best_of(self.members.iter().enumerate()).map(|(_, m)| m)
    }

    /// Makes the current top member the best, recording the improvement.
    fn record_best(&mut self) {
        if let Some(top) = self.top().cloned() {
            self.improvements.push(Improvement {
                generation: self.generation,
                evaluations: self.evaluations,
                old: self.best.take(),
                new: top.clone(),
            });
            self.best = Some(top);
            self.stall = 0;
        }
    }

    /// The `k` fittest members (ties by position), for migration.
    pub fn emigrants(&self, k: usize) -> Vec<Member> {
        let mut order: Vec<usize> = (0..self.members.len()).collect();
        order.sort_by(|&a, &b| {
            self.members[b]
                .eval
                .fitness
                .total_cmp(&self.members[a].eval.fitness)
                .then(a.cmp(&b))
        });
        order
            .into_iter()
            .take(k)
            .map(|i| self.members[i].clone())
            .collect()
    }
}

/// A plan to start from: random, as the GA's initial plans, or a crawl gait's for the gait
/// search.
fn fresh_plan(strategy: Strategy, genes: &[ModuleId], p: &GaParams, rng: &mut ChaCha8Rng) -> Plan {
    match strategy {
        Strategy::Gait => fresh_gait_plan(genes, p, rng),
        _ => random_plan(genes, p.init_min_length, p.init_max_length, rng),
    }
}

/// The fittest of `candidates`, with its key (island, seed, position); ties go to the first.
/// The one best-of reduction: populations, islands, trackers and studies all use it.
pub fn best_of<'a, K>(
    candidates: impl IntoIterator<Item = (K, &'a Member)>,
) -> Option<(K, &'a Member)> {
    candidates.into_iter().reduce(|a, b| {
        if b.1.eval.fitness > a.1.eval.fitness {
            b
        } else {
            a
        }
    })
}

/// The size of an improvement of an island's best plan (the paper's look-ahead horizon): the
/// number of modules from the first position where the new best differs from the old one to the
/// end of the new best's executed prefix (0 when they differ only after it). Returns (first
/// differing position, size).
pub fn improvement_size(old: &Member, new: &Member) -> (usize, usize) {
    let first = old
        .plan
        .iter()
        .zip(&new.plan)
        .position(|(a, b)| a != b)
        .unwrap_or(old.plan.len().min(new.plan.len()));
    let executed = new.eval.executed as usize;
    (first, executed.saturating_sub(first))
}

/// A child that keeps its parent's genes `0..kept` has the parent's evaluation when those genes
/// cover everything the parent's simulation looked at: the executed prefix and the module that
/// stopped it (or the prefix that reached the goal). The simulator being deterministic, the
/// child's simulation would give the same result bit for bit.
fn inherited(parent: &Member, kept: usize) -> Option<Evaluation> {
    let e = &parent.eval;
    let looked_at = match (&e.stop, e.reached) {
        (Some(s), _) => s.module_index as usize + 1,
        (None, true) => e.executed as usize,
        // The plan ran out of modules: a longer child might go further.
        (None, false) => return None,
    };
    (kept >= looked_at).then(|| e.clone())
}
