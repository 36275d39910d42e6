#!/usr/bin/env bash
# Pages of /dev/shm a run touches, against the segments' size (BENCHMARKS, "Shared memory").
# Reads lines "ISLANDS WORKERS POPULATION MAX_LENGTH" on stdin; prints each with the KiB in use
# (du -sk) and the segments' KiB (du -sk --apparent-size), eight seconds into `selfplan plan` of
# the step scenario with no stopping rule. FLAGS adds flags (--topology full, --migrants 30).
# Run it alone on the machine (no other selfplan), from the project root, after
# `cargo build --release`.
set -euo pipefail
bin=${BIN:-target/release/selfplan}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
sc=$tmp/scenario.toml
while read -r islands workers population max_length; do
  sed -e "s|\.\./robots/|$PWD/robots/|" \
      -e "s|^population = 40|population = $population\nmax_length = $max_length|" \
      -e "s|^max_generations = .*|max_generations = 1000000|" \
      -e "s|^max_evaluations = .*|max_evaluations = 100000000000|" \
      -e "s|^stop_on_goal = .*|stop_on_goal = false|" scenarios/step-5in.toml >"$sc"
  # shellcheck disable=SC2086
  "$bin" plan "$sc" --islands "$islands" --workers "$workers" ${FLAGS:-} --quiet --out "$tmp/plan.json" >/dev/null 2>&1 &
  p=$!
  sleep 8
  echo "$islands $workers $population $max_length $(du -sk /dev/shm | cut -f1) $(du -sk --apparent-size /dev/shm | cut -f1)"
  kill -TERM "$p"; wait "$p" 2>/dev/null || true
  sleep 1
done
