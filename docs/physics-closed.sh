#!/usr/bin/env bash
# Issue 27's closed loop against the open loop (BENCHMARKS "Issue 27 / Closed loop"): the fresh
# plans of docs/physics.sh (the step seeds 1-10, the 4 x 4 in stairs seeds 1-5, the walk and the
# step down) and the shipped step plan replayed by `selfplan physics --replan-every K` (K = 40
# unless K= says), re-planned in process from where MuJoCo's robot stands; writes
# docs/physics-closed/<case>/closed-loop.json, a log per case and docs/physics-closed/table.md
# (python3 docs/physics-closed-table.py docs/physics docs/physics-closed: the open loop's
# verdicts beside). Run from the workspace root after `cargo build --release` and docs/physics.sh
# (its plans). BIN=, OUT=, JOBS= (default 2), PHYSICS_FLAGS= as docs/physics.sh.
set -uo pipefail
bin=${BIN:-target/release/selfplan}
out=${OUT:-docs/physics-closed}
plans=${PLANS:-docs/physics/plans}
# SCENARIOS= the scenarios the plans were made on (docs/physics.sh's OUT/scenarios/ with
# LIMB_CLEARANCE= or STABILITY_MARGIN=; the shipped step plan is then skipped).
scenarios=${SCENARIOS:-scenarios}
k=${K:-40}
jobs=${JOBS:-2}
mkdir -p "$out"
cases=()
[ "$scenarios" = scenarios ] && cases+=("step-5in:shipped:plans/step-5in.json")
for s in ${STEP_SEEDS:-1 2 3 4 5 6 7 8 9 10}; do cases+=("step-5in:$s:$plans/step-5in-$s.json"); done
for s in ${STAIRS_SEEDS:-1 2 3 4 5}; do cases+=("stairs-4x4in:$s:$plans/stairs-4x4in-$s.json"); done
cases+=("walk-24in:1:$plans/walk-24in-1.json" "step-down-4in:1:$plans/step-down-4in-1.json")
closed() {
  IFS=: read -r sc seed plan <<<"$1"
  name="$sc-$seed"
  # shellcheck disable=SC2086
  "$bin" physics "$scenarios/$sc.toml" "$plan" --replan-every "$k" --out "$out/$name" ${PHYSICS_FLAGS:-} >"$out/$name.log" 2>&1
  echo "$name: exit $? $(tail -n 1 "$out/$name.log")"
}
export -f closed
export bin out k scenarios
printf '%s\n' "${cases[@]}" | xargs -P "$jobs" -I{} bash -c 'closed "$1"' _ {}
python3 docs/physics-closed-table.py docs/physics "$out" >"$out/table.md"
