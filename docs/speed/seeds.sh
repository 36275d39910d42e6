#!/usr/bin/env bash
# The wall time and evaluations of `selfplan plan` over seeds, as a user runs it (processes, and
# in process), for two builds interleaved seed by seed (so the machine's noise falls on both):
#   docs/speed/seeds.sh NEW_BIN_DIR REF_BIN_DIR SCENARIO SEEDS
# e.g. docs/speed/seeds.sh target/release /tmp/selfplan-ref-d6c9b02/target/release scenarios/step-5in.toml 10
# Prints one row per run and the medians.
set -u
new=$1 ref=$2 sc=$3 seeds=$4
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
now() { date +%s.%N; }
printf 'build\tmode\tseed\treached\tevaluations\twall_s\n'
for s in $(seq 1 "$seeds"); do
  for who in new ref; do
    b=$new; [ "$who" = ref ] && b=$ref
    for mode in processes in-process; do
      f=(); [ "$mode" = in-process ] && f=(--in-process)
      t=$(now)
      "$b/selfplan" plan "$sc" --seed "$s" --quiet "${f[@]}" --out "$tmp/p.json" >/dev/null 2>&1
      w=$(awk -v a="$(now)" -v b="$t" 'BEGIN {printf "%.3f", a - b}')
      printf '%s\t%s\t%s\t%s\t%s\t%s\n' "$who" "$mode" "$s" \
        "$(jq -r '.reached' "$tmp/p.json" 2>/dev/null)" "$(jq -r '.evaluations' "$tmp/p.json" 2>/dev/null)" "$w"
      rm -f "$tmp/p.json"
    done
  done
done | tee "$tmp/rows"
for who in new ref; do
  for mode in processes in-process; do
    awk -F'\t' -v w="$who" -v m="$mode" '$1 == w && $2 == m {print $6}' "$tmp/rows" | sort -g |
      awk -v w="$who" -v m="$mode" '{v[NR] = $1} END {med = (NR % 2) ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2; printf "median %s %s: %.3f s over %d runs\n", w, m, med, NR}'
  done
done
