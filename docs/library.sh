#!/usr/bin/env bash
# The learned library's transfer table of BENCHMARKS ("Learned gaits"): learn on the walk, the
# 5 in step and the 4 x 4 in stairs into one library (seeds 1..LEARN_SEEDS, 2 macros each), then
# plan the held-out terrains (the 6 in step, the 4 in step down, the 3 x 5 in stairs) with seeds
# 1..SEEDS, with and without `--library`. Writes docs/library/lib.toml, docs/library/runs.csv (a
# row per run) and prints the table. Run from the workspace root after `cargo build --release`.
set -uo pipefail
seeds=${SEEDS:-10}; learn_seeds=${LEARN_SEEDS:-3}
bin=target/release/selfplan; out=docs/library; work=$(mktemp -d); mkdir -p "$out"
lib="$out/lib.toml"; rm -f "$lib"
for sc in ${LEARN:-walk-24in step-5in stairs-4x4in}; do
  "$bin" learn "scenarios/$sc.toml" --seeds "$learn_seeds" --macros 2 --quiet \
    --out "$work/learn-$sc" --library "$lib" | grep -E "^(before|after|wrote $lib)"
done
csv="$out/runs.csv"
echo "scenario,seed,method,exit,reached,evaluations,modules_applied,fitness" > "$csv"
for sc in ${HELD_OUT:-step-6in-28in step-down-4in stairs-3x5in}; do
  for seed in $(seq 1 "$seeds"); do
    for method in plain library; do
      f="$work/$sc-$seed-$method.json"; extra=()
      [ "$method" = library ] && extra=(--library "$lib")
      "$bin" plan "scenarios/$sc.toml" --seed "$seed" --in-process --quiet --out "$f" \
        "${extra[@]}" >/dev/null 2>&1; rc=$?
      r=false; e=""; m=""; fit=""
      if [ -s "$f" ]; then
        r=$(jq -r .reached "$f"); e=$(jq -r .evaluations "$f")
        m=$(jq -r .incremental.modules_applied "$f"); fit=$(jq -r .fitness "$f")
      fi
      echo "$sc,$seed,$method,$rc,$r,$e,$m,$fit" >> "$csv"
    done
  done
done
rm -rf "$work"
python3 - "$csv" <<'PY'
import csv, statistics, sys
rows = list(csv.DictReader(open(sys.argv[1])))
print("| scenario | method | reached | median evaluations (reached) | median modules applied (reached) |")
print("|---|---|---|---|---|")
for sc in dict.fromkeys(r["scenario"] for r in rows):
    for m in ("plain", "library"):
        rs = [r for r in rows if r["scenario"] == sc and r["method"] == m]
        ok = [r for r in rs if r["reached"] == "true"]
        med = lambda k: f"{statistics.median(int(r[k]) for r in ok):,.0f}" if ok else "-"
        print(f"| {sc} | {m} | {len(ok)}/{len(rs)} | {med('evaluations')} | {med('modules_applied')} |")
PY
