#!/usr/bin/env python3
"""A paired table of two variants over seeds: `paired-table.py RUNS.csv COLUMN A B` reads rows
(scenario, seed, COLUMN, reached, evaluations, modules_applied), and prints per scenario each
variant's successes and median evaluations and modules applied to success, and the exact
two-sided Wilcoxon signed-rank p of modules applied over the seeds both reached."""
import csv
import statistics
import sys
from itertools import product


def wilcoxon_p(diffs):
    """Exact two-sided Wilcoxon signed-rank p (zero differences dropped, ties given mid-ranks)."""
    d = [x for x in diffs if x != 0]
    n = len(d)
    if n == 0:
        return 1.0
    order = sorted(range(n), key=lambda i: abs(d[i]))
    ranks = [0.0] * n
    i = 0
    while i < n:
        j = i
        while j + 1 < n and abs(d[order[j + 1]]) == abs(d[order[i]]):
            j += 1
        for k in range(i, j + 1):
            ranks[order[k]] = (i + j) / 2 + 1
        i = j + 1
    # Doubled ranks are integers: count sign assignments by their positive rank sum.
    twice = [int(round(2 * r)) for r in ranks]
    counts = {0: 1}
    for r in twice:
        nxt = dict(counts)
        for s, c in counts.items():
            nxt[s + r] = nxt.get(s + r, 0) + c
        counts = nxt
    total = sum(twice)
    w = sum(t for t, x in zip(twice, d) if x > 0)
    lo = min(w, total - w)
    tail = sum(c for s, c in counts.items() if s <= lo)
    return min(1.0, 2 * tail / 2**n)


def main():
    path, column, a, b = sys.argv[1:5]
    rows = list(csv.DictReader(open(path)))
    print(f"| scenario | {column} | reached | median evaluations to success | median modules applied to success | paired p (modules, {a} vs {b}) |")
    print("|---|---|---:|---:|---:|---:|")
    for sc in dict.fromkeys(r["scenario"] for r in rows):
        by = {v: {r["seed"]: r for r in rows if r["scenario"] == sc and r[column] == v} for v in (a, b)}
        both = [s for s in by[a] if s in by[b] and by[a][s]["reached"] == "true" and by[b][s]["reached"] == "true"]
        p = wilcoxon_p([int(by[a][s]["modules_applied"]) - int(by[b][s]["modules_applied"]) for s in both])
        for v in (a, b):
            ok = [r for r in by[v].values() if r["reached"] == "true"]
            med = lambda k: f"{statistics.median(int(r[k]) for r in ok):,.0f}" if ok else "-"
            pc = f"{p:.3f} ({len(both)} seeds)" if v == a else ""
            print(f"| {sc} | {v} | {len(ok)}/{len(by[v])} | {med('evaluations')} | {med('modules_applied')} | {pc} |")


if __name__ == "__main__":
    main()
