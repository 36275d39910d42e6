#!/usr/bin/env python3
"""Prints the Markdown tables of BENCHMARKS' issue 14 section from docs/compare/*/summary.csv."""
import csv, glob, os, sys

def f(x, nd=0):
    if x in ("", None):
        return "-"
    v = float(x)
    return f"{v:,.{nd}f}"

order = sys.argv[1:] or sorted(os.path.basename(os.path.dirname(p)) for p in glob.glob("docs/compare/*/summary.csv"))
for sc in order:
    p = f"docs/compare/{sc}/summary.csv"
    if not os.path.exists(p):
        continue
    rows = list(csv.DictReader(open(p)))
    print(f"#### {sc}\n")
    print("| planner | reached | 95% interval | median evaluations to success [95% bootstrap] | median modules to success | median wall s | final fitness median [q1, q3] | p (evaluations) vs islands | p (fitness) vs islands |")
    print("|---|---:|---|---|---:|---:|---|---:|---:|")
    for r in rows:
        med = f(r["median_evaluations_to_success"])
        if med != "-":
            med += f" [{f(r['bootstrap_low'])}, {f(r['bootstrap_high'])}]"
        pe = r["p_evaluations_vs_islands"]
        pf = r["p_fitness_vs_islands"]
        print(f"| {r['method']} | {r['successes']}/{r['runs']} | {float(r['wilson_low']):.2f}-{float(r['wilson_high']):.2f} | {med} | {f(r['median_modules_to_success'])} | {f(r['median_wall_s'], 2)} | {f(r['median_final_fitness'], 2)} [{f(r['fitness_q1'], 2)}, {f(r['fitness_q3'], 2)}] | {('%.2g' % float(pe)) if pe else '-'} | {('%.2g' % float(pf)) if pf else '-'} |")
    print()
