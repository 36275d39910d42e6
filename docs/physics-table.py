#!/usr/bin/env python3
"""The calibration table of BENCHMARKS' issue 27 from `docs/physics.sh`'s output:
`physics-table.py DIR` reads DIR/<case>/physics.json and prints, per replayed plan, the verdict,
the first departure (cause, module), whether the goal was reached in physics, the body's position
error (median, worst), the worst orientation error, the worst slip and the worst torque ratio,
then the count of each first cause."""
import collections
import glob
import json
import os
import sys

d = sys.argv[1] if len(sys.argv) > 1 else "docs/physics"
rows = []
for p in sorted(glob.glob(os.path.join(d, "*", "physics.json"))):
    r = json.load(open(p))
    rows.append((os.path.basename(os.path.dirname(p)), r))
print("| plan | verdict | first departure | at module | goal in physics | body error median / worst (mm) | worst orientation error (deg) | worst slip (mm) | worst torque ratio |")
print("|---|---|---|---:|---|---:|---:|---:|---:|")
causes = collections.Counter()
for name, r in rows:
    f = r["first"]
    causes[f["cause"] if f else "held"] += 1
    print(f"| {name} | {r['verdict']} | {f['cause'] + ': ' + f['detail'] if f else '-'} | "
          f"{('module ' + str(f['index']) + ', pose ' + str(f['pose'])) if f else '-'} of {r['poses']} | {'yes' if r['goal_reached'] else 'no'} | "
          f"{r['body_error_m']['median'] * 1000:.1f} / {r['body_error_m']['max'] * 1000:.1f} | "
          f"{r['tilt_error_deg']['max']:.2f} | {r['max_slip_m'] * 1000:.1f} | {r['max_torque_ratio']:.2f} |")
print()
print(", ".join(f"{k}: {v}" for k, v in causes.most_common()), f"(of {len(rows)})")
