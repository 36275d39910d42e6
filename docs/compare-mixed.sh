#!/usr/bin/env bash
# Issue 26's tables beyond the step (BENCHMARKS "Issue 26"): the default planner (islands of
# mixed strategies) against RMHC with the tuned settings (2 climbers, restarts after
# 5,000 steps), the gait search and best-first, 20 seeds on each scenario, at the paper's
# 320,000 evaluations; writes docs/compare-mixed/<scenario>/ (compare.csv, summary.csv, the plot).
# Run from the workspace root after `cargo build --release`.
set -uo pipefail
seeds=${SEEDS:-20}
for sc in ${SCENARIOS:-walk-24in step-down-4in stairs-3x5in stairs-4x4in step-6in-28in}; do
  mkdir -p docs/compare-mixed
  target/release/selfplan compare "scenarios/$sc.toml" --methods islands,rmhc,gait,best-first \
    --climbers 2 --restart-after 5000 --seeds "$seeds" --budget 320000 \
    --out "docs/compare-mixed/$sc" > "docs/compare-mixed/$sc.log" 2>&1 || echo "$sc: exit $?"
done
