#!/usr/bin/env bash
# Every terrain scenario of issue 28 over seeds 1..SEEDS (default 10), as `selfplan plan` runs
# them (processes, 2 cores), and the 5 in step as a 1 cm elevation map against the exact step.
# Writes OUT/terrain-seeds.csv (scenario, seed, reached, evaluations, wall_s) and prints a
# Markdown table (reached, median evaluations, median wall time).
# Run: docs/terrain-seeds.sh [OUT] (SEEDS=10, SCENARIOS="block gap ...").
set -eu
cd "$(dirname "$0")/.."
out=${1:-target/terrain-seeds}; mkdir -p "$out"
seeds=${SEEDS:-10}
scenarios=${SCENARIOS:-"block gap slope-15deg chimney boulder rocks dem step-5in step-map"}
bin=target/release/selfplan
[ -x "$bin" ] || cargo build --release --bin selfplan
python3 docs/step-map.py "$out/maps"
csv="$out/terrain-seeds.csv"; echo "scenario,seed,reached,evaluations,wall_s" > "$csv"
for n in $scenarios; do
  sc=scenarios/$n.toml; [ "$n" = step-map ] && sc=$out/maps/step-map.toml
  for s in $(seq 1 "$seeds"); do
    t0=$(date +%s.%N)
    "$bin" plan "$sc" --seed "$s" --quiet --out "$out/$n-$s.json" >/dev/null 2>&1 || true
    t1=$(date +%s.%N)
    r=$(python3 -c "import json,sys; d=json.load(open(sys.argv[1])); print(str(d['reached']).lower(), d['evaluations'])" "$out/$n-$s.json" 2>/dev/null || echo "false 0")
    echo "$n,$s,${r% *},${r#* },$(echo "$t1 - $t0" | bc)" >> "$csv"
  done
done
python3 - "$csv" <<'PY'
import csv, statistics, sys
rows = list(csv.DictReader(open(sys.argv[1])))
print("| scenario | reached | median evaluations (reached) | median wall s |")
print("|---|---|---|---|")
for n in dict.fromkeys(r["scenario"] for r in rows):
    rs = [r for r in rows if r["scenario"] == n]
    ok = [r for r in rs if r["reached"] == "true"]
    ev = statistics.median(int(r["evaluations"]) for r in ok) if ok else float("nan")
    wall = statistics.median(float(r["wall_s"]) for r in rs)
    print(f"| {n} | {len(ok)}/{len(rs)} | {ev:,.0f} | {wall:.1f} |")
PY
