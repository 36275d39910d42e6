//! The GA's operators: tournament selection, single-point crossover with an independent cut in
//! each parent, and mutation to a module of the reduced inventory.

use rand::Rng;
use selfplan_proto::ModuleId;

/// Inclusive bounds on a plan's length.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LengthBounds {
    pub min: usize,
    pub max: usize,
}

impl LengthBounds {
    /// Whether `len` is within the bounds.
    pub fn contains(&self, len: usize) -> bool {
        (self.min..=self.max).contains(&len)
    }
}

/// Draws a site (cut point or mutation position) in `0..=last`. With `tail_mean <= 0` the draw is
/// uniform, as in the paper. Otherwise half the draws are uniform and half fall `g` sites before
/// `last`, `g` exponentially distributed with mean `tail_mean` (clamped at 0): most changes then
/// happen near where the plan stopped, some anywhere (limited backtracking stays possible).
pub fn draw_site(last: usize, tail_mean: f64, rng: &mut impl Rng) -> usize {
    if tail_mean <= 0.0 || rng.random_bool(0.5) {
        return rng.random_range(0..=last);
    }
    let u: f64 = rng.random_range(f64::EPSILON..1.0);
    let back = (-tail_mean * u.ln()).floor();
    if back >= last as f64 {
        0
    } else {
        last - back as usize
    }
}

/// How many times crossover redraws its cut points before it gives the parents back unchanged.
const CUT_TRIES: usize = 16;

/// The result of one crossover: two children and the cut points (in A and in B) that made them.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Crossed {
    pub child_a: Vec<ModuleId>,
    pub child_b: Vec<ModuleId>,
    /// `None` when no pair of cut points within `CUT_TRIES` gave children within the bounds and
    /// the children are copies of the parents.
    pub cuts: Option<(usize, usize)>,
}

/// Single-point crossover with an independent cut in each parent: `child_a` is `a[..c1]` followed
/// by `b[c2..]`, `child_b` is `b[..c2]` followed by `a[c1..]`. The cuts are drawn uniformly in
/// `0..=cut_a` and `0..=cut_b` (each clamped to its parent's length; pass the length for the
/// paper's uniform cut) by [`draw_site`] with `tail_mean`; draws giving a child outside `bounds`
/// are redrawn.
pub fn crossover(
    a: &[ModuleId],
    cut_a: usize,
    b: &[ModuleId],
    cut_b: usize,
    tail_mean: f64,
    bounds: LengthBounds,
    rng: &mut impl Rng,
) -> Crossed {
    for _ in 0..CUT_TRIES {
        let c1 = draw_site(cut_a.min(a.len()), tail_mean, rng);
        let c2 = draw_site(cut_b.min(b.len()), tail_mean, rng);
        let la = c1 + (b.len() - c2);
        let lb = c2 + (a.len() - c1);
        if bounds.contains(la) && bounds.contains(lb) {
            let mut child_a = Vec::with_capacity(la);
            child_a.extend_from_slice(&a[..c1]);
            child_a.extend_from_slice(&b[c2..]);
            let mut child_b = Vec::with_capacity(lb);
            child_b.extend_from_slice(&b[..c2]);
            child_b.extend_from_slice(&a[c1..]);
            return Crossed {
                child_a,
                child_b,
                cuts: Some((c1, c2)),
            };
        }
    }
    Crossed {
        child_a: a.to_vec(),
        child_b: b.to_vec(),
        cuts: None,
    }
}

/// Replaces the gene at a position drawn uniformly from `0..=last` (clamped to the plan; pass
/// `len - 1` for the paper's uniform choice) with a module drawn uniformly from `genes` (the
/// reduced inventory). Returns the position, or `None` for an empty plan or inventory.
pub fn mutate(
    plan: &mut [ModuleId],
    last: usize,
    tail_mean: f64,
    genes: &[ModuleId],
    rng: &mut impl Rng,
) -> Option<usize> {
    if plan.is_empty() || genes.is_empty() {
        return None;
    }
    let at = draw_site(last.min(plan.len() - 1), tail_mean, rng);
    plan[at] = genes[rng.random_range(0..genes.len())];
    Some(at)
}

/// A random plan of a length drawn uniformly from `min..=max`, genes from `genes`.
pub fn random_plan(
    genes: &[ModuleId],
    min: usize,
    max: usize,
    rng: &mut impl Rng,
) -> Vec<ModuleId> {
    if genes.is_empty() {
        return Vec::new();
    }
    let len = rng.random_range(min..=max.max(min));
    (0..len)
        .map(|_| genes[rng.random_range(0..genes.len())])
        .collect()
}

/// Tournament selection: the fittest of `size` members drawn with replacement (ties go to the
/// first drawn). `fitness[i]` is member i's fitness. Returns an index.
pub fn tournament(fitness: &[f64], size: usize, rng: &mut impl Rng) -> usize {
    let mut best = rng.random_range(0..fitness.len());
    for _ in 1..size.max(1) {
        let c = rng.random_range(0..fitness.len());
        if fitness[c] > fitness[best] {
            best = c;
        }
    }
    best
}

/// Inserts a module drawn uniformly from `genes` at a position drawn from `0..=last` (clamped to
/// the plan's length), if the plan stays within `max` genes. Returns the position.
pub fn insert_gene(
    plan: &mut Vec<ModuleId>,
    last: usize,
    tail_mean: f64,
    genes: &[ModuleId],
    max: usize,
    rng: &mut impl Rng,
) -> Option<usize> {
    if genes.is_empty() || plan.len() >= max {
        return None;
    }
    let at = draw_site(last.min(plan.len()), tail_mean, rng);
    plan.insert(at, genes[rng.random_range(0..genes.len())]);
    Some(at)
}

/// Deletes the gene at a position drawn from `0..=last` (clamped to the plan), if the plan stays
/// at least `min` genes long. Returns the position.
pub fn delete_gene(
    plan: &mut Vec<ModuleId>,
    last: usize,
    tail_mean: f64,
    min: usize,
    rng: &mut impl Rng,
) -> Option<usize> {
    if plan.len() <= min || plan.is_empty() {
        return None;
    }
    let at = draw_site(last.min(plan.len() - 1), tail_mean, rng);
    plan.remove(at);
    Some(at)
}
