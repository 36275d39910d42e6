#!/usr/bin/env python3
"""BENCHMARKS' issue 26 tables from `compare.csv` files: `mixed-table.py A/compare.csv [B/compare.csv ...]`.

Rows are grouped by (method, settings), so the same planner at two settings (untuned and tuned, from
two runs of `selfplan compare`) gets two lines; the first group of `islands` is the reference. Per
line: successes with the 95% Wilson interval, median evaluations and modules applied to success,
and the exact two-sided paired Wilcoxon signed-rank p against the reference over the seeds both
ran, a seed a planner missed counting as worse than any success (as `compare`'s summary.csv does:
misses on both sides drop out)."""
import csv
import math
import os
import statistics
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from stats import wilson  # noqa: E402


def wilcoxon_p(x, y):
    """Exact two-sided signed-rank p of x - y (infinities allowed: inf - inf drops out)."""
    d = []
    for a, b in zip(x, y):
        if a == b or (math.isinf(a) and math.isinf(b)):
            continue
        d.append(a - b)
    n = len(d)
    if n == 0:
        return 1.0
    d.sort(key=abs)
    ranks2 = [0] * n
    i = 0
    while i < n:
        j = i
        while j + 1 < n and abs(d[j + 1]) == abs(d[i]):
            j += 1
        for k in range(i, j + 1):
            ranks2[k] = i + j + 2
        i = j + 1
    w2 = sum(r for v, r in zip(d, ranks2) if v > 0)
    total2 = sum(ranks2)
    dist = [0.0] * (total2 + 1)
    dist[0] = 1.0
    reach = 0
    for r in ranks2:
        for s in range(reach, -1, -1):
            p = dist[s] * 0.5
            dist[s] = p
            dist[s + r] += p
        reach += r
    far = abs(2 * w2 - total2)
    return min(1.0, sum(p for s, p in enumerate(dist) if abs(2 * s - total2) >= far))


def fmt(v):
    return "-" if v is None else f"{v:,.0f}"


def pfmt(p):
    return "-" if p is None else (f"{p:.2g}" if p < 0.01 else f"{p:.3f}")


def main():
    rows = []
    for path in sys.argv[1:]:
        rows += list(csv.DictReader(open(path)))
    groups = {}
    for r in rows:
        groups.setdefault((r["method"], r["settings"]), {})[r["seed"]] = r
    ref = next((g for g in groups if g[0] == "islands"), None)

    def cost(r, key):
        return float(r[key]) if r["reached"] == "true" else math.inf

    print("| planner | settings | reached [95% Wilson] | median evaluations to success | median modules applied to success | p (modules, paired, vs islands) | p (evaluations) |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for (m, s), by in groups.items():
        ok = [r for r in by.values() if r["reached"] == "true"]
        lo, hi = wilson(len(ok), len(by))
        med = lambda k: statistics.median(float(r[k]) for r in ok) if ok else None
        pm = pe = None
        if ref is not None and (m, s) != ref:
            seeds = [k for k in by if k in groups[ref]]
            a, b = [by[k] for k in seeds], [groups[ref][k] for k in seeds]
            pm = wilcoxon_p([cost(r, "modules_applied_to_success") for r in a],
                            [cost(r, "modules_applied_to_success") for r in b])
            pe = wilcoxon_p([cost(r, "evaluations_to_success") for r in a],
                            [cost(r, "evaluations_to_success") for r in b])
        print(f"| {m} | {s.replace(';', ' ')} | {len(ok)}/{len(by)} [{lo:.2f}, {hi:.2f}] | "
              f"{fmt(med('evaluations_to_success'))} | {fmt(med('modules_applied_to_success'))} | "
              f"{pfmt(pm)} | {pfmt(pe)} |")


if __name__ == "__main__":
    main()
