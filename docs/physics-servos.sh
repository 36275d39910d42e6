#!/usr/bin/env bash
# BENCHMARKS "Issue 27", the servos: the shipped step plan replayed at several servo gains and
# times per pose; one table row each (kp, kv, T, poses replayed, body error, first departure).
# BIN= another binary; JOBS= replays at once (default 2); GRID= "kp kv T" triples, comma-separated.
set -uo pipefail
export bin=${BIN:-target/release/selfplan}
grid=${GRID:-"200 2 0.5,500 2 0.5,1000 2 0.5,1000 5 0.5,2000 5 0.5,200 2 2,500 2 2,1000 2 2,1000 5 2"}
row() {
  set -- $1
  local out
  out=$(mktemp -d)
  # shellcheck disable=SC2086
  "$bin" physics scenarios/step-5in.toml plans/step-5in.json --kp "$1" --kv "$2" --seconds-per-pose "$3" --out "$out" ${PHYSICS_FLAGS:-} >/dev/null 2>&1
  python3 - "$out/physics.json" "$1" "$2" "$3" <<'PY'
import json, sys
r = json.load(open(sys.argv[1])); f = r["first"]
first = f"{f['cause']} at module {f['index']} ({f['module']:03d} {f['phase']}): {f['detail']}" if f else "held"
print(f"| {sys.argv[2]} | {sys.argv[3]} | {sys.argv[4]} | {r['poses_replayed']} | {r['body_error_m']['median']*1000:.1f} / {r['body_error_m']['max']*1000:.1f} | {'yes' if r['goal_reached'] else 'no'} | {first} |")
PY
  rm -rf "$out"
}
export -f row
# The rows in the grid's order, whatever order they finish in.
tr ',' '\n' <<<"$grid" | nl -ba -w1 -s: | xargs -P "${JOBS:-2}" -I{} bash -c 'line="$1"; printf "%s %s\n" "${line%%:*}" "$(row "${line#*:}")"' _ {} | sort -n | cut -d' ' -f2-
