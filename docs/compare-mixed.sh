#!/usr/bin/env bash
# Issue 26's tables (BENCHMARKS "Issue 26"), 20 seeds on each scenario at the paper's 320,000
# evaluations, seeds 1..SEEDS (tuning seeds are compare's own, 1,000,001.., never a test seed).
#   MODE=mixed (the default): the default planner (islands of mixed strategies) against RMHC with
#     the tuned settings (2 climbers, restarts after 5,000 steps), the gait search and
#     best-first at their defaults; writes docs/compare-mixed/<scenario>/.
#   MODE=untuned: RMHC at its defaults (the other three's defaults are the mixed run's, the same
#     bits); writes docs/compare-untuned/<scenario>/.
#   MODE=tuned: `compare --tune` (every planner, the islands included, picks one of its four
#     settings on TUNE_SEEDS tuning seeds); writes docs/compare-tuned/<scenario>/.
# The tables: python3 docs/mixed-table.py docs/compare-{mixed,untuned}/<scenario>/compare.csv
# Run from the workspace root after `cargo build --release` (BIN= another binary).
set -uo pipefail
seeds=${SEEDS:-20}
mode=${MODE:-mixed}
case "$mode" in
  mixed) dir=docs/compare-mixed; flags=(--methods islands,rmhc,gait,best-first --climbers 2 --restart-after 5000) ;;
  untuned) dir=docs/compare-untuned; flags=(--methods rmhc) ;;
  tuned) dir=docs/compare-tuned; flags=(--methods islands,rmhc,gait,best-first --tune --tune-seeds "${TUNE_SEEDS:-2}") ;;
  *) echo "MODE must be mixed, untuned or tuned" >&2; exit 2 ;;
esac
mkdir -p "$dir"
for sc in ${SCENARIOS:-step-5in walk-24in step-down-4in stairs-3x5in stairs-4x4in stairs-8x4in step-6in-28in}; do
  "${BIN:-target/release/selfplan}" compare "scenarios/$sc.toml" "${flags[@]}" --seeds "$seeds" \
    --budget "${BUDGET:-320000}" --out "$dir/$sc" > "$dir/$sc.log" 2>&1 || echo "$sc: exit $?"
done
