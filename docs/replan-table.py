#!/usr/bin/env python3
"""Tables of docs/replan/runs.csv (written by docs/replan.sh) for BENCHMARKS: per scenario, surprise
and share of the old plan executed, how many re-plans could start (the executed modules run on the
new terrain), how many reached the goal, and the median evaluations and wall time of re-planning
against planning the new scenario from scratch with the same seed (paired, over the seeds where
both reached the goal)."""
import csv, statistics, sys

path = sys.argv[1] if len(sys.argv) > 1 else "docs/replan/runs.csv"
rows = list(csv.DictReader(open(path)))
scratch = {(r["scenario"], r["surprise"], r["seed"]): r for r in rows if r["method"] == "scratch"}
med = lambda xs: statistics.median(xs) if xs else float("nan")
print("| scenario | surprise | executed | re-plans started | reached: re-plan / scratch | median evaluations, re-plan | scratch (same seeds) | ratio of medians | median wall s, re-plan | scratch |")
print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|")
for sc in dict.fromkeys(r["scenario"] for r in rows):
    for surprise in ("closer", "further", "higher"):
        for share in ("25", "50", "75"):
            rp = [r for r in rows if r["scenario"] == sc and r["surprise"] == surprise and r["share"] == share and r["method"] == "replan"]
            if not rp:
                continue
            started = [r for r in rp if r["exit"] in ("0", "1")]
            pairs = [(r, scratch[(sc, surprise, r["seed"])]) for r in started
                     if r["reached"] == "true" and scratch[(sc, surprise, r["seed"])]["reached"] == "true"]
            er = med([int(a["evaluations"]) for a, _ in pairs])
            es = med([int(b["evaluations"]) for _, b in pairs])
            wr = med([float(a["wall_s"]) for a, _ in pairs])
            ws = med([float(b["wall_s"]) for _, b in pairs])
            reached_r = sum(r["reached"] == "true" for r in started)
            reached_s = sum(scratch[(sc, surprise, r["seed"])]["reached"] == "true" for r in rp)
            ratio = f"{es / er:.1f}x" if pairs and er > 0 else "-"
            fmt = lambda x, f: ("-" if x != x else f.format(x))
            print(f"| {sc} | {surprise} | {share}% | {len(started)}/{len(rp)} | {reached_r} / {reached_s} | {fmt(er, '{:,.0f}')} | {fmt(es, '{:,.0f}')} | {ratio} | {fmt(wr, '{:.2f}')} | {fmt(ws, '{:.2f}')} |")
allp = []
for r in rows:
    if r["method"] == "replan" and r["reached"] == "true":
        s = scratch[(r["scenario"], r["surprise"], r["seed"])]
        if s["reached"] == "true":
            allp.append((int(r["evaluations"]), int(s["evaluations"])))
if allp:
    print()
    print(f"over every pair where both reached ({len(allp)}): median evaluations re-plan {med([a for a, _ in allp]):,.0f}, scratch {med([b for _, b in allp]):,.0f}; median of per-pair ratios scratch/re-plan {med([b / a for a, b in allp]):.1f}x")
