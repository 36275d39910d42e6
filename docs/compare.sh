#!/usr/bin/env bash
# The planner comparison of BENCHMARKS ("Issue 14"): every planner, 20 seeds, the scenario's
# evaluation budget, on each scenario below; writes docs/compare/<scenario>/.
# Run from the workspace root after `cargo build --release`.
set -euo pipefail
seeds=${SEEDS:-20}
for sc in ${SCENARIOS:-walk-24in step-5in step-3in-12in step-down-4in stairs-4x4in step-6in-28in stairs-3x5in}; do
  target/release/selfplan compare "scenarios/$sc.toml" --seeds "$seeds" --out "docs/compare/$sc" \
    > "docs/compare/$sc.log" 2>&1 || echo "$sc: exit $?"
done
