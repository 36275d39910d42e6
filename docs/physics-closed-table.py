#!/usr/bin/env python3
"""The closed loop against the open loop (BENCHMARKS' issue 27) from `docs/physics-closed.sh`'s
output: `physics-closed-table.py OPEN CLOSED` reads OPEN/<case>/physics.json (docs/physics.sh)
and CLOSED/<case>/closed-loop.json and prints, per plan, the open loop's verdict and first cause,
the closed loop's, its segments, how often the rest of the plan was kept, re-plans, how often it went on open loop (a measured state it could not plan from), the evaluations they spent and the modules executed
in MuJoCo, then the held counts."""
import glob
import json
import os
import sys

open_dir, closed_dir = sys.argv[1], sys.argv[2]
print("| plan | open loop | closed loop | segments | rest kept | re-plans | went on open loop | evaluations | modules in MuJoCo |")
print("|---|---|---|---:|---:|---:|---:|---:|---:|")
held = {"open": 0, "closed": 0}
n = 0
for p in sorted(glob.glob(os.path.join(closed_dir, "*", "closed-loop.json"))):
    name = os.path.basename(os.path.dirname(p))
    c = json.load(open(p))
    o_path = os.path.join(open_dir, name, "physics.json")
    o = json.load(open(o_path)) if os.path.exists(o_path) else None
    n += 1
    if o and o["verdict"] == "held":
        held["open"] += 1
    if c["verdict"] == "held":
        held["closed"] += 1
    ov = "-" if o is None else ("held" if o["verdict"] == "held" else f"{o['cause']} (module {o['first']['index']})")
    cv = "held" if c["verdict"] == "held" else f"{c['cause']} (segment {len(c['segments']) - 1})"
    print(f"| {name} | {ov} | {cv} | {len(c['segments'])} | {c['kept']} | {c['replans']} | {c.get('open_loop', 0)} | {c['evaluations']:,} | {c['modules_executed']} |")
print()
print(f"held: open loop {held['open']}, closed loop {held['closed']} (of {n})")
