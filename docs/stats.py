"""Statistics the docs' tables share: the Wilson score interval of a success rate and a bootstrap
interval of a median. Plain Python (no numpy or scipy), so every script here runs anywhere."""
import math
import random
import statistics


def wilson(k, n, z=1.959963984540054):
    """The 95% (by default) Wilson score interval of k successes in n trials."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def bootstrap_median(xs, rounds=2000, seed=12345):
    """The median of xs and the 2.5-97.5 percentile interval of `rounds` bootstrapped medians
    (seeded: the same figures every time)."""
    if not xs:
        return (math.nan, math.nan, math.nan)
    rng = random.Random(seed)
    meds = sorted(statistics.median(rng.choices(xs, k=len(xs))) for _ in range(rounds))
    return (statistics.median(xs), meds[int(0.025 * rounds)], meds[int(0.975 * rounds) - 1])
