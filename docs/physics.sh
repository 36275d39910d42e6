#!/usr/bin/env bash
# Issue 27's calibration table (BENCHMARKS "Issue 27"): the shipped plans and fresh plans (the
# step seeds 1-10, the 4 x 4 in stairs seeds 1-5, the walk and the step down, seed 1) replayed in
# MuJoCo by `selfplan physics` at its defaults; writes docs/physics/<case>/physics.json and
# docs/physics/runs.csv (the table: python3 docs/physics-table.py docs/physics).
# Run from the workspace root after `cargo build --release` (BIN= another binary; PHYSICS_FLAGS=
# extra flags for every replay).
set -uo pipefail
bin=${BIN:-target/release/selfplan}
out=${OUT:-docs/physics}
mkdir -p "$out/plans"
cases=()
for sc in step-5in stairs-4x4in walk-24in; do cases+=("$sc:shipped:plans/$sc.json"); done
for s in ${STEP_SEEDS:-1 2 3 4 5 6 7 8 9 10}; do cases+=("step-5in:$s:"); done
for s in ${STAIRS_SEEDS:-1 2 3 4 5}; do cases+=("stairs-4x4in:$s:"); done
cases+=("walk-24in:1:" "step-down-4in:1:")
for c in "${cases[@]}"; do
  IFS=: read -r sc seed plan <<<"$c"
  name="$sc-$seed"
  if [ -z "$plan" ]; then
    plan="$out/plans/$name.json"
    [ -s "$plan" ] || "$bin" plan "scenarios/$sc.toml" --seed "$seed" --in-process --quiet --out "$plan" >/dev/null 2>&1
  fi
  # shellcheck disable=SC2086
  "$bin" physics "scenarios/$sc.toml" "$plan" --out "$out/$name" ${PHYSICS_FLAGS:-} > "$out/$name.log" 2>&1
  echo "$name: exit $? $(tail -n 1 "$out/$name.log")"
done
python3 docs/physics-table.py "$out" > "$out/table.md"
