#!/usr/bin/env bash
# Prints BENCHMARKS' issue 26 tables from docs/compare-mixed.sh's three modes: per scenario, the
# untuned table (the default planner, the gait search and best-first at their defaults, RMHC at
# its defaults and at the issue's settings) and, where measured, the tuned one (`compare --tune`).
for sc in ${SCENARIOS:-step-5in walk-24in stairs-4x4in stairs-8x4in step-6in-28in step-down-4in stairs-3x5in}; do
  m=docs/compare-mixed/$sc/compare.csv; u=docs/compare-untuned/$sc/compare.csv; t=docs/compare-tuned/$sc/compare.csv
  [ -f "$m" ] || continue
  echo "#### $sc, untuned"; echo
  if [ -f "$u" ]; then python3 docs/mixed-table.py "$m" "$u"; else python3 docs/mixed-table.py "$m"; fi
  echo
  if [ -f "$t" ] && [ "$(wc -l < "$t")" -gt 80 ]; then
    echo "#### $sc, tuned (\`compare --tune --tune-seeds 2\`)"; echo
    python3 docs/mixed-table.py "$t"; echo
  fi
done
