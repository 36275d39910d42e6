#!/usr/bin/env bash
# The simulator of two builds on the same plans: those a search of this build asks for in the
# run `speed-sim` times (the scenario's islands in process, seed 1, 20,000 evaluations, every
# plan simulated from the start), thinned to about N, counted in instructions under callgrind
# (this VM has no hardware counters and its wall time moves by 20% or more between runs).
#   docs/speed/search-plans.sh REF_TREE SCENARIO_NAME [N]
# e.g. docs/speed/search-plans.sh /tmp/selfplan-ref-d6c9b02 step-5in 3000
# REF_TREE is a checkout of the reference with its release build (the speed checks leave one in
# $TMPDIR/selfplan-ref-d6c9b02); the bench file is copied into it for the build, then removed.
# Prints each build's modules executed, the fingerprint of its evaluations and its instructions.
set -eu
ref=$1 sc=$2 n=${3:-3000}
root=$(cd "$(dirname "$0")/../.." && pwd)
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
bench() { # TREE NAME [CARGO_FLAGS...] -> the path of its bench NAME
  local tree=$1 name=$2; shift 2
  (cd "$tree" && CARGO_TARGET_DIR="$tree/target" cargo bench -p selfplan-coordinator --bench "$name" "$@" --no-run --message-format=json 2>/dev/null) |
    jq -r --arg n "$name" 'select(.executable != null and .target.name == $n) | .executable' | tail -1
}
new_bin=$(bench "$root" workload --features process,pictures)
record_bin=$(bench "$root" record_plans --features process,pictures)
cp "$root/coordinator/benches/workload.rs" "$ref/coordinator/benches/workload.rs"
cp "$ref/coordinator/Cargo.toml" "$tmp/Cargo.toml.ref"
grep -q 'name = "workload"' "$ref/coordinator/Cargo.toml" ||
  printf '\n[[bench]]\nname = "workload"\nharness = false\n' >> "$ref/coordinator/Cargo.toml"
ref_bin=$(bench "$ref" workload)
cp "$tmp/Cargo.toml.ref" "$ref/coordinator/Cargo.toml"; rm -f "$ref/coordinator/benches/workload.rs"
# The search's plans, recorded by this build, thinned the same way for both.
SC=$sc OUT="$tmp/all.txt" "$record_bin" >/dev/null
every=$(( ($(wc -l < "$tmp/all.txt") + n - 1) / n ))
awk -v k="$every" 'NR % k == 0' "$tmp/all.txt" > "$tmp/plans.txt"
for who in new ref; do
  b=$new_bin; [ "$who" = ref ] && b=$ref_bin
  out=$(SC=$sc N=1000000 PLANS="$tmp/plans.txt" valgrind --tool=callgrind --callgrind-out-file="$tmp/cg.$who" "$b" 2>&1)
  printf '%s\t%s\t%s\n' "$who" "$(grep -o '[0-9]* plans, [0-9]* modules executed, fingerprint [0-9a-f]*' <<<"$out")" \
    "$(grep -o 'refs: *[0-9,]*' <<<"$out" | tr -d ' ,' | cut -d: -f2) instructions"
done
