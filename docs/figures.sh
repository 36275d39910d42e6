#!/usr/bin/env bash
# Every figure of README.md and BENCHMARKS.md that the simulator's model decides, re-measured in
# one run on the release build (the multi-host figures: deploy/bench-hosts.sh, as root).
#
#   docs/figures.sh [OUT]        # default OUT=/tmp/selfplan-figures; logs and files land there
#
# Each part prints the Markdown or the lines BENCHMARKS.md quotes; the plans it finds for seed 1
# are the shipped ones in plans/ (copy them over when the model changes), but the step's: that
# one is seed 3's, the first of seeds 1-10 whose plan holds in MuJoCo (docs/physics.sh).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
out=${1:-/tmp/selfplan-figures}
mkdir -p "$out"
cd "$root"
cargo build --release --workspace --quiet
sp=target/release/selfplan
parts=${PARTS:-step stairs paper walk solar shows horizon learn islands speed}   # also: transfer
for part in $parts; do
  case $part in
  step) # the 5 in step over 10 seeds, in process (the bench) and as processes
    cargo bench -q -p selfplan-coordinator --bench step 2>/dev/null | tee "$out/step-bench.md"
    BENCH_SEEDS=10 BENCH_SCENARIO=scenarios/step-5in-paper-ga.toml \
      cargo bench -q -p selfplan-coordinator --bench step 2>/dev/null | tee "$out/step-paper-ga.md"
    ;;
  stairs) # the 4 x 4 in stairs with the island defaults, 5 seeds
    for s in 1 2 3 4 5; do
      $sp plan scenarios/stairs-4x4in.toml --seed $s --out "$out/stairs-$s.json" --quiet | tail -n 4 | tee "$out/stairs-$s.log"
    done ;;
  paper) # the stairs with the paper's settings (1 population of 1000, 80 generations)
    for s in 1 2 3 4 5; do
      $sp plan scenarios/stairs-4x4in-paper.toml --seed $s --out "$out/paper-$s.json" --quiet | tail -n 4 | tee "$out/paper-$s.log" || true
    done ;;
  walk) $sp plan scenarios/walk-24in.toml --seed 1 --out "$out/walk-24in.json" --quiet | tail -n 4 ;;
  solar) $sp plan scenarios/walk-48in-solar.toml --seed 1 --out "$out/walk-48in-solar.json" --quiet | tail -n 4 ;;
  shows) # the pictures of docs/ for the step (the shipped plan: seed 3)
    $sp plan scenarios/step-5in.toml --seed 3 --out "$out/step-5in.json" --quiet | tail -n 4
    $sp show scenarios/step-5in.toml "$out/step-5in.json" --out "$out/show" ;;
  horizon) $sp horizon scenarios/walk-24in.toml --seeds 10 --out "$out/horizon" --quiet | tee "$out/horizon.log" ;;
  learn) $sp learn scenarios/stairs-4x4in.toml --seeds 3 --out "$out/learn" --quiet | tee "$out/learn.log" ;;
  transfer) # about 80 min on 2 cores with the model of issue 10
    $sp learn scenarios/stairs-4x4in.toml --seeds 5 --out "$out/transfer" --transfer scenarios/stairs-3x5in.toml --quiet | tee "$out/transfer.log" ;;
  islands) BENCH_PARTS=1,2 cargo bench -q -p selfplan-coordinator --bench islands 2>/dev/null | tee "$out/islands.md" ;;
  speed) # issue 13: wall time as selfplan plan runs it, the simulator, the scaling (about 25 min)
    cargo bench -q -p selfplan-coordinator --bench speed 2>/dev/null | tee "$out/speed-step.md"
    BENCH_SCENARIO=scenarios/stairs-4x4in.toml BENCH_SEEDS=5 BENCH_MODES=incremental,in-process \
      cargo bench -q -p selfplan-coordinator --bench speed 2>/dev/null | tee "$out/speed-stairs.md"
    BENCH_SCENARIO=scenarios/stairs-4x4in.toml BENCH_SEEDS=1 BENCH_MODES=full,incremental \
      cargo bench -q -p selfplan-coordinator --bench speed 2>/dev/null | tee "$out/speed-stairs-full.md"
    cargo bench -q -p selfplan-coordinator --bench simulator 2>/dev/null | tee "$out/simulator.md"
    BENCH_SCALING=1 cargo bench -q -p selfplan-coordinator --bench speed 2>/dev/null | tee "$out/scaling.md" ;;
  esac
done
