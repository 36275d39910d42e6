#!/usr/bin/env bash
# Operators where the plan stops (BENCHMARKS, issue 26 part 4): the default planner with its
# crossover cuts and mutations drawn near the stop (`ga.tail_mean = 3`, the default) against the
# same planner with uniform sites (`ga.tail_mean = 0`), seeds 1..SEEDS on each scenario, in
# process (the same bits as processes). Writes docs/tail/runs.csv and prints the table with the
# paired Wilcoxon p over seeds both reached. Run from the workspace root after
# `cargo build --release`.
set -uo pipefail
seeds=${SEEDS:-10}; bin=target/release/selfplan; out=docs/tail; mkdir -p "$out"
work=$(mktemp -d); csv="$out/runs.csv"
echo "scenario,seed,tail_mean,reached,evaluations,modules_applied" > "$csv"
for sc in ${SCENARIOS:-walk-24in step-5in stairs-4x4in}; do
  for tail in 3 0; do
    s="scenarios/.tail-$sc-$tail.toml"
    sed "s/^\[ga\]$/[ga]\ntail_mean = $tail.0/" "scenarios/$sc.toml" > "$s"
    for seed in $(seq 1 "$seeds"); do
      f="$work/$sc-$tail-$seed.json"
      "$bin" plan "$s" --seed "$seed" --in-process --quiet --out "$f" >/dev/null 2>&1
      echo "$sc,$seed,$tail,$(jq -r '[.reached, .evaluations, .incremental.modules_applied] | join(",")' "$f")" >> "$csv"
    done
    rm -f "$s"
  done
done
rm -rf "$work"
python3 docs/paired-table.py "$csv" tail_mean 3 0
