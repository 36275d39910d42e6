#!/usr/bin/env bash
# The re-planning table of BENCHMARKS ("Issue 15"): for the step and the stairs, plan with seeds
# 1..SEEDS on the scenario as mapped; then, for each surprise (the terrain 5 cm closer, 5 cm
# further, the first riser 1 in higher) and each share of the old plan executed (25%, 50%, 75% of
# its executed modules), re-plan with the same seed from where the robot stands, and plan the
# surprise's scenario from scratch with that seed. Writes docs/replan/runs.csv (a row per run);
# `python3 docs/replan-table.py` makes the tables. Run from the workspace root after
# `cargo build --release`.
set -uo pipefail
seeds=${SEEDS:-10}
out=docs/replan; work=$(mktemp -d); mkdir -p "$out"
csv="$out/runs.csv"
echo "scenario,surprise,share,executed,seed,method,exit,reached,evaluations,wall_s" > "$csv"
row() { # scenario surprise share k seed method rc file wall
  local r=false e=""
  if [ -s "$8" ]; then r=$(jq -r .reached "$8"); e=$(jq -r .evaluations "$8"); fi
  echo "$1,$2,$3,$4,$5,$6,$7,$r,$e,$9" >> "$csv"
}
timed() { local t0 t1; t0=$(date +%s.%N); "$@" >/dev/null 2>&1; rc=$?; t1=$(date +%s.%N); wall=$(awk -v a="$t1" -v b="$t0" 'BEGIN {printf "%.3f", a - b}'); }
for sc in ${SCENARIOS:-step-5in stairs-4x4in}; do
  src=scenarios/$sc.toml
  for surprise in closer further higher; do
    dst=scenarios/.replan-$sc-$surprise.toml
    python3 - "$src" "$dst" "$surprise" <<'PY'
import re, sys, tomllib
src, dst, surprise = sys.argv[1:]
out, first = [], True
for line in open(src).read().split("\n"):
    m = re.match(r"(\s*(at|goal_x)\s*=\s*)([-0-9.eE+]+)(.*)", line)
    if m and surprise in ("closer", "further"):
        d = -0.05 if surprise == "closer" else 0.05
        line = f"{m.group(1)}{float(m.group(3)) + d:.4f}{m.group(4)}"
    m = re.match(r"(\s*rise\s*=\s*)([-0-9.eE+]+)(.*)", line)
    if m and surprise == "higher" and first:
        line = f"{m.group(1)}{float(m.group(2)) + 0.0254:.4f}{m.group(3)}"
        first = False
    out.append(line)
tomllib.loads("\n".join(out))
open(dst, "w").write("\n".join(out))
PY
  done
  for s in $(seq 1 "$seeds"); do
    old="$work/$sc-old-$s.json"
    timed target/release/selfplan plan "$src" --seed "$s" --quiet --out "$old"
    row "$sc" none 0 0 "$s" plan "$rc" "$old" "$wall"
    [ -s "$old" ] || continue
    e=$(jq .executed "$old")
    for surprise in closer further higher; do
      dst=scenarios/.replan-$sc-$surprise.toml
      f="$work/$sc-$surprise-scratch-$s.json"
      timed target/release/selfplan plan "$dst" --seed "$s" --quiet --out "$f"
      row "$sc" "$surprise" 0 0 "$s" scratch "$rc" "$f" "$wall"
      for share in 25 50 75; do
        k=$(( e * share / 100 ))
        f="$work/$sc-$surprise-$share-$s.json"
        timed target/release/selfplan replan "$dst" "$old" --executed "$k" --seed "$s" --quiet --out "$f"
        row "$sc" "$surprise" "$share" "$k" "$s" replan "$rc" "$f" "$wall"
      done
    done
  done
  rm -f scenarios/.replan-"$sc"-*.toml
done
