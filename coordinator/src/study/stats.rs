//! The statistics of `compare`: a success rate's 95% interval (Wilson), a median's bootstrap
//! interval, and the paired Wilcoxon signed-rank test with its exact p-value. Pure functions;
//! the bootstrap draws from a seeded ChaCha stream, so a summary is the same for the same runs.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// z of a two-sided 95% interval.
pub const Z95: f64 = 1.959_963_984_540_054;

/// The Wilson score interval of `successes` out of `trials` at `z` (`(0, 1)` for no trials).
pub fn wilson(successes: u64, trials: u64, z: f64) -> (f64, f64) {
    if trials == 0 {
        return (0.0, 1.0);
    }
    let n = trials as f64;
    let p = successes.min(trials) as f64 / n;
    let z2 = z * z;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = z * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt() / (1.0 + z2 / n);
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// The median of `values` (the mean of the middle two for an even count); `None` when empty.
/// NaNs sort last (a total order), so they do not stop it.
pub fn median(values: &[f64]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    })
}

/// The `q` quantile (0..=1) of `values` by linear interpolation; `None` when empty.
pub fn quantile(values: &[f64], q: f64) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let pos = q.clamp(0.0, 1.0) * (v.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    Some(v[lo] + (v[hi] - v[lo]) * (pos - lo as f64))
}

/// A 95% percentile-bootstrap interval of the median of `values`: `resamples` resamples with
/// replacement drawn from ChaCha8 seeded with `seed`. `None` when empty.
pub fn bootstrap_median(values: &[f64], resamples: usize, seed: u64) -> Option<(f64, f64)> {
    if values.is_empty() {
        return None;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut medians = Vec::with_capacity(resamples.max(1));
    let mut draw = vec![0.0; values.len()];
    for _ in 0..resamples.max(1) {
        for d in draw.iter_mut() {
            *d = values[rng.random_range(0..values.len())];
        }
        medians.extend(median(&draw));
    }
    Some((quantile(&medians, 0.025)?, quantile(&medians, 0.975)?))
}

/// The result of a paired test.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Paired {
    /// Pairs that differ (ties, equal pairs, are dropped as Wilcoxon's test does).
    pub n: usize,
    /// Sum of the ranks of the positive differences (x - y > 0).
    pub w_plus: f64,
    /// Two-sided p-value, exact (over every assignment of signs to the ranks, ties averaged).
    pub p: f64,
}

/// The Wilcoxon signed-rank test of paired samples `x` and `y` (same length; extra entries of
/// the longer are ignored): ranks of |x - y| (ties get the mean rank, zero differences are
/// dropped), W+ the sum of the positive ones, and the exact two-sided p-value of W+ being at
/// least as far from its mean under the null that each sign is a fair coin (computed by
/// dynamic programming over doubled ranks, so it is exact for any n). `p` is 1 with no pair
/// that differs.
pub fn wilcoxon_signed_rank(x: &[f64], y: &[f64]) -> Paired {
    let mut d: Vec<f64> = x
        .iter()
        .zip(y)
        .map(|(a, b)| a - b)
        .filter(|d| *d != 0.0 && !d.is_nan())
        .collect();
    let n = d.len();
    if n == 0 {
        return Paired {
            n: 0,
            w_plus: 0.0,
            p: 1.0,
        };
    }
    d.sort_by(|a, b| a.abs().total_cmp(&b.abs()));
    // Doubled ranks (integers even with ties averaged).
    let mut ranks2 = vec![0usize; n];
    let mut i = 0;
    while i < n {
        let mut j = i;
        while j + 1 < n && d[j + 1].abs() == d[i].abs() {
            j += 1;
        }
        // Ranks i+1 ..= j+1, mean (i + j + 2) / 2, doubled: i + j + 2.
        for r in &mut ranks2[i..=j] {
            *r = i + j + 2;
        }
        i = j + 1;
    }
    let w2: usize = d
        .iter()
        .zip(&ranks2)
        .filter(|(d, _)| **d > 0.0)
        .map(|(_, r)| r)
        .sum();
    let total2: usize = ranks2.iter().sum();
    // Distribution of the doubled W+ under fair signs.
    let mut dist = vec![0.0f64; total2 + 1];
    dist[0] = 1.0;
    let mut reach = 0;
    for &r in &ranks2 {
        for s in (0..=reach).rev() {
            let p = dist[s] * 0.5;
            dist[s] = p;
            dist[s + r] += p;
        }
        reach += r;
    }
    // Two-sided: at least as far from the mean (total2 / 2) as the observed.
    let far = (2 * w2).abs_diff(total2);
    let p: f64 = dist
        .iter()
        .enumerate()
        .filter(|(s, _)| (2 * s).abs_diff(total2) >= far)
        .map(|(_, p)| p)
        .sum();
    Paired {
        n,
        w_plus: w2 as f64 / 2.0,
        p: p.min(1.0),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_matches_published_values() {
        // 8 of 10: 0.490 to 0.943 (Wilson 1927, as tabulated by Newcombe 1998).
        let (lo, hi) = wilson(8, 10, Z95);
        assert!(
            (lo - 0.4902).abs() < 1e-3 && (hi - 0.9433).abs() < 1e-3,
            "{lo} {hi}"
        );
        let (lo, hi) = wilson(0, 20, Z95);
        assert_eq!(lo, 0.0);
        assert!((hi - 0.1611).abs() < 1e-3, "{hi}");
        let (lo, hi) = wilson(20, 20, Z95);
        assert!((lo - 0.8389).abs() < 1e-3 && hi == 1.0, "{lo}");
        assert_eq!(wilson(0, 0, Z95), (0.0, 1.0));
    }

    #[test]
    fn medians_and_quantiles() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), Some(2.5));
        assert_eq!(median(&[]), None);
        assert_eq!(quantile(&[1.0, 2.0, 3.0, 4.0, 5.0], 0.25), Some(2.0));
    }

    #[test]
    fn the_bootstrap_is_seeded_and_brackets_the_median() {
        let v: Vec<f64> = (1..=21).map(f64::from).collect();
        let a = bootstrap_median(&v, 2000, 7).unwrap();
        assert_eq!(a, bootstrap_median(&v, 2000, 7).unwrap());
        assert!(
            a.0 <= 11.0 && 11.0 <= a.1 && a.0 >= 5.0 && a.1 <= 17.0,
            "{a:?}"
        );
        assert_eq!(bootstrap_median(&[5.0], 100, 1), Some((5.0, 5.0)));
    }

    #[test]
    fn wilcoxon_exact_p_values() {
        // All 6 differences positive, no ties: p = 2 / 2^6.
        let x = [2.0, 3.0, 4.0, 5.0, 6.0, 7.0];
        let y = [1.0; 6];
        let t = wilcoxon_signed_rank(&x, &y);
        assert_eq!(t.n, 6);
        assert!((t.p - 2.0 / 64.0).abs() < 1e-12, "{t:?}");
        assert_eq!(t.w_plus, 21.0);
        // Symmetric differences: p = 1.
        let t = wilcoxon_signed_rank(&[1.0, -1.0, 2.0, -2.0], &[0.0; 4]);
        assert!((t.p - 1.0).abs() < 1e-12, "{t:?}");
        // Equal pairs are dropped; nothing differs: p = 1.
        assert_eq!(wilcoxon_signed_rank(&[1.0, 2.0], &[1.0, 2.0]).p, 1.0);
        // A classic example (n = 10, W+ = 9 with ranks 1..10 no ties): exact two-sided p of
        // W <= 9 is 2 * 10/1024 = 0.0195...
        let d = [-1.0, 2.0, -3.0, -4.0, -5.0, 6.0, -7.0, -8.0, -9.0, -10.0];
        let t = wilcoxon_signed_rank(&d, &[0.0; 10]);
        assert_eq!(t.w_plus, 8.0);
        // P(W+ <= 8) for n = 10 is 25/1024 (Wilcoxon table), two-sided 50/1024.
        assert!((t.p - 50.0 / 1024.0).abs() < 1e-12, "{t:?}");
    }

    #[test]
    fn tied_ranks_are_averaged() {
        let t = wilcoxon_signed_rank(&[1.0, 1.0, -1.0], &[0.0; 3]);
        assert_eq!(t.w_plus, 4.0, "ranks 2, 2, 2");
        // Sign patterns of three equal ranks: W+ in {0, 2, 4, 6}, 1 3 3 1 / 8; |W+ - 3| >= 1 always.
        assert!((t.p - 1.0).abs() < 1e-12);
    }
}
