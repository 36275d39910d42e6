#!/usr/bin/env bash
# Issue 27's calibration table (BENCHMARKS "Issue 27"): the shipped plans and fresh plans (the
# step seeds 1-10, the 4 x 4 in stairs seeds 1-5, the walk and the step down, seed 1) replayed in
# MuJoCo by `selfplan physics` at its defaults; writes docs/physics/<case>/physics.json, a log per
# case and docs/physics/table.md (python3 docs/physics-table.py docs/physics).
# Run from the workspace root after `cargo build --release`. BIN= another binary; OUT= another
# directory; JOBS= replays at once (default 2); PHYSICS_FLAGS= extra flags for every replay;
# LIMB_CLEARANCE=metres and STABILITY_MARGIN=metres plan and replay copies of the scenarios with
# `sim.limb_clearance` and `sim.stability_margin` set (written to OUT/scenarios/; the shipped
# plans are then skipped: they were planned without them).
set -uo pipefail
bin=${BIN:-target/release/selfplan}
out=${OUT:-docs/physics}
jobs=${JOBS:-2}
mkdir -p "$out/plans"
edited() { [ -n "${LIMB_CLEARANCE:-}${STABILITY_MARGIN:-}" ]; }
scenario() {
  if edited; then
    local copy="$out/scenarios/$1.toml"
    if [ ! -s "$copy" ]; then
      mkdir -p "$out/scenarios"
      local robots
      robots=$(realpath --relative-to="$out/scenarios" robots)
      sed -e "s#\"\\.\\./robots/#\"$robots/#" \
        -e "s/^contact_tolerance = \\(.*\\)$/contact_tolerance = \\1\nlimb_clearance = ${LIMB_CLEARANCE:-0.0}/" \
        -e "s/^stability_margin = .*$/stability_margin = ${STABILITY_MARGIN:-0.005}/" \
        "scenarios/$1.toml" >"$copy"
      grep -q "^limb_clearance = " "$copy" && grep -q "^stability_margin = " "$copy" ||
        { echo "no [sim] contact_tolerance or stability_margin in $1" >&2; exit 2; }
    fi
    echo "$copy"
  else
    echo "scenarios/$1.toml"
  fi
}
cases=()
if ! edited; then
  for sc in step-5in stairs-4x4in walk-24in; do cases+=("$sc:shipped:plans/$sc.json"); done
fi
for s in ${STEP_SEEDS:-1 2 3 4 5 6 7 8 9 10}; do cases+=("step-5in:$s:"); done
for s in ${STAIRS_SEEDS:-1 2 3 4 5}; do cases+=("stairs-4x4in:$s:"); done
cases+=("walk-24in:1:" "step-down-4in:1:")
# Plans first, one at a time (each planner uses both cores), then the replays side by side.
for c in "${cases[@]}"; do
  IFS=: read -r sc seed plan <<<"$c"
  if [ -z "$plan" ]; then
    plan="$out/plans/$sc-$seed.json"
    [ -s "$plan" ] || "$bin" plan "$(scenario "$sc")" --seed "$seed" --in-process --quiet --out "$plan" >/dev/null 2>&1
  fi
done
replay() {
  IFS=: read -r sc seed plan <<<"$1"
  name="$sc-$seed"
  [ -n "$plan" ] || plan="$out/plans/$name.json"
  # shellcheck disable=SC2086
  "$bin" physics "$(scenario "$sc")" "$plan" --out "$out/$name" ${PHYSICS_FLAGS:-} >"$out/$name.log" 2>&1
  echo "$name: exit $? $(tail -n 1 "$out/$name.log")"
}
export -f replay scenario edited
export bin out
printf '%s\n' "${cases[@]}" | xargs -P "$jobs" -I{} bash -c 'replay "$1"' _ {}
python3 docs/physics-table.py "$out" >"$out/table.md"
