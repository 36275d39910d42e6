//! Repeated patterns in a plan, found with Rabin-Karp: a rolling hash over the module ids of
//! every window of a length, windows grouped by hash, every hash match confirmed by comparing
//! the ids (so a collision never makes a false pattern). Occurrences are chosen left to right
//! without overlap. Pure.

use selfplan_proto::ModuleId;
use std::collections::HashMap;

/// A sequence of modules that occurs at least twice in a plan, without overlap.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Pattern {
    pub genes: Vec<ModuleId>,
    /// Start of each occurrence, ascending, none overlapping the one before.
    pub positions: Vec<usize>,
}

impl Pattern {
    /// Modules the pattern would save as one macro gene: length x repeats.
    pub fn coverage(&self) -> usize {
        self.genes.len() * self.positions.len()
    }
}

const BASE: u64 = 1_000_003;

/// Every pattern of `min_len..=max_len` modules that occurs at least twice without overlap.
pub fn repeated_patterns(plan: &[ModuleId], min_len: usize, max_len: usize) -> Vec<Pattern> {
    let mut out = Vec::new();
    let min_len = min_len.max(1);
    for len in min_len..=max_len.min(plan.len() / 2) {
        // Rolling hash of each window of `len` ids (wrapping arithmetic: a polynomial mod 2^64).
        let top = (1..len).fold(1u64, |p, _| p.wrapping_mul(BASE));
        let mut h = 0u64;
        let mut groups: HashMap<u64, Vec<usize>> = HashMap::new();
        for (i, g) in plan.iter().enumerate() {
            if i >= len {
                let gone = u64::from(plan[i - len].get()) + 1;
                h = h.wrapping_sub(gone.wrapping_mul(top));
            }
            h = h.wrapping_mul(BASE).wrapping_add(u64::from(g.get()) + 1);
            if i + 1 >= len {
                groups.entry(h).or_default().push(i + 1 - len);
            }
        }
        let mut found: Vec<Pattern> = Vec::new();
        for starts in groups.into_values().filter(|s| s.len() >= 2) {
            // Confirm: split the hash group into classes of equal windows.
            let mut classes: Vec<Vec<usize>> = Vec::new();
            for s in starts {
                let w = &plan[s..s + len];
                match classes.iter_mut().find(|c| &plan[c[0]..c[0] + len] == w) {
                    Some(c) => c.push(s),
                    None => classes.push(vec![s]),
                }
            }
            for mut c in classes {
                c.sort_unstable();
                let positions = non_overlapping(&c, len);
                if positions.len() >= 2 {
                    found.push(Pattern {
                        genes: plan[positions[0]..positions[0] + len].to_vec(),
                        positions,
                    });
                }
            }
        }
        found.sort_by_key(|p| p.positions[0]);
        out.extend(found);
    }
    out
}

fn non_overlapping(starts: &[usize], len: usize) -> Vec<usize> {
    let mut out: Vec<usize> = Vec::new();
    for &s in starts {
        if out.last().is_none_or(|&l| s >= l + len) {
            out.push(s);
        }
    }
    out
}

/// A pattern with its score.
#[derive(Clone, Debug, PartialEq)]
pub struct Ranked {
    pub pattern: Pattern,
    /// Distinct features (e.g. stair steps) its occurrences sit at.
    pub features: usize,
    pub score: f64,
}

/// Ranks patterns by coverage (length x repeats) times the share of the terrain's `features`
/// (for stairs, its steps) at which an occurrence sits: a pattern repeated once at each step
/// scores its whole coverage, one at half the steps half of it. `feature(position)` names the
/// feature at a plan position, `None` for none; with `features` 0 (flat terrain) the score is
/// the coverage. Best first; ties to the longer, then the earlier pattern.
pub fn rank_patterns(
    patterns: Vec<Pattern>,
    features: usize,
    feature: impl Fn(usize) -> Option<usize>,
) -> Vec<Ranked> {
    let mut ranked: Vec<Ranked> = patterns
        .into_iter()
        .map(|p| {
            let mut f: Vec<usize> = p.positions.iter().filter_map(|&i| feature(i)).collect();
            f.sort_unstable();
            f.dedup();
            let share = if features == 0 {
                1.0
            } else {
                f.len().min(features) as f64 / features as f64
            };
            let score = p.coverage() as f64 * share;
            Ranked {
                pattern: p,
                features: f.len(),
                score,
            }
        })
        .collect();
    ranked.sort_by(|a, b| {
        b.score
            .total_cmp(&a.score)
            .then(b.pattern.genes.len().cmp(&a.pattern.genes.len()))
            .then(a.pattern.positions[0].cmp(&b.pattern.positions[0]))
    });
    ranked
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn ids(v: &[u16]) -> Vec<ModuleId> {
        v.iter().copied().map(ModuleId).collect()
    }

    /// The obvious search: compare every window with every later one.
    fn naive(plan: &[ModuleId], min_len: usize, max_len: usize) -> Vec<Pattern> {
        let mut out = Vec::new();
        for len in min_len.max(1)..=max_len.min(plan.len() / 2) {
            let mut seen: Vec<Vec<ModuleId>> = Vec::new();
            let mut found = Vec::new();
            for s in 0..=plan.len() - len {
                let w = plan[s..s + len].to_vec();
                if seen.contains(&w) {
                    continue;
                }
                let starts: Vec<usize> = (s..=plan.len() - len)
                    .filter(|&t| plan[t..t + len] == w[..])
                    .collect();
                seen.push(w.clone());
                let positions = non_overlapping(&starts, len);
                if positions.len() >= 2 {
                    found.push(Pattern {
                        genes: w,
                        positions,
                    });
                }
            }
            found.sort_by_key(|p| p.positions[0]);
            out.extend(found);
        }
        out
    }

    #[test]
    fn finds_a_pattern_repeated_at_each_step() {
        let unit = [101u16, 201, 301, 401, 1, 1, 5, 6, 102, 202, 302, 402];
        let mut plan = Vec::new();
        for k in 0..4u16 {
            plan.extend_from_slice(&[10 + k, 20 + k]);
            plan.extend_from_slice(&unit);
        }
        let plan = ids(&plan);
        let found = repeated_patterns(&plan, 4, 20);
        let top = rank_patterns(found, 4, |i| Some(i / 14));
        assert_eq!(top[0].pattern.genes, ids(&unit));
        assert_eq!(top[0].pattern.positions, vec![2, 16, 30, 44]);
        assert_eq!(top[0].features, 4);
    }

    #[test]
    fn overlapping_occurrences_are_not_counted_twice() {
        let plan = ids(&[1, 1, 1, 1, 1]);
        let p = repeated_patterns(&plan, 2, 2);
        assert_eq!(p.len(), 1);
        assert_eq!(p[0].positions, vec![0, 2]);
    }

    proptest! {
        #[test]
        fn rabin_karp_agrees_with_the_naive_search(
            genes in proptest::collection::vec(0u16..4, 0..80),
            min in 1usize..4,
            extra in 0usize..8,
        ) {
            let plan = ids(&genes);
            prop_assert_eq!(repeated_patterns(&plan, min, min + extra), naive(&plan, min, min + extra));
        }
    }
}
