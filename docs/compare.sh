#!/usr/bin/env bash
# The planner comparison of BENCHMARKS ("Issue 14"): every planner, 20 seeds, on each scenario
# below; writes docs/compare/<scenario>/. The budget is each scenario's own (320,000 evaluations,
# the paper's) except the stairs', whose files allow 1,280,000: they are compared at the paper's
# 320,000 too. Run from the workspace root after `cargo build --release`.
set -euo pipefail
seeds=${SEEDS:-20}
for sc in ${SCENARIOS:-walk-24in step-5in step-3in-12in step-down-4in stairs-4x4in step-6in-28in stairs-3x5in}; do
  target/release/selfplan compare "scenarios/$sc.toml" --seeds "$seeds" --budget 320000 \
    --out "docs/compare/$sc" > "docs/compare/$sc.log" 2>&1 || echo "$sc: exit $?"
done
