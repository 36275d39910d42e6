#!/usr/bin/env bash
# The multi-host figures of BENCHMARKS.md, on 2 simulated hosts (deploy/sim-hosts.sh). Needs root.
#
#   sudo deploy/bench-hosts.sh [REPEATS]
#
# 1. Latency of one Zenoh hop between the hosts, over the veth links with mutual TLS: `selfplan
#    probe ping` against `probe echo`, a 420-byte payload (a 200-gene migrant as the bridge puts
#    it), half the round trip; then iceoryx2 within a host (`cargo bench -p selfplan-proto --bench
#    latency`, the same 200 genes) for comparison.
# 2. Evaluation throughput (simulated modules per second of wall time) of the same 4 islands and
#    2 sim-workers: 1 host, against 2 hosts of 2 islands and 1 worker each, deterministic mode,
#    step-5in for 1000 generations without stopping at the goal, REPEATS times (default 3)
#    alternately; the ratio of each pair and their median.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/.." && pwd)
repeats=${1:-3}
[ "$(id -u)" -eq 0 ] || { echo "$0: needs root" >&2; exit 2; }
selfplan=${SELFPLAN:-$root/target/release/selfplan}
[ -x "$selfplan" ] || (cd "$root" && cargo build --release --bin selfplan)
tag="bh$(($$ % 1000000))"
work=$(mktemp -d "/tmp/selfplan-bench-$tag-XXXX")
pids=()
cleanup() {
    for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
    "$here/sim-hosts.sh" down "$tag"
    rm -rf "$work"
}
trap cleanup EXIT
net=$("$here/sim-hosts.sh" up "$tag" 2)
"$here/make-certs.sh" "$work/certs" h0 h1 >/dev/null
cat >"$work/run.toml" <<EOF
lease_ms = 1000
grace_s = 10
[tls]
ca = "certs/ca.pem"
[[host]]
name = "h0"
endpoint = "tls/$net.1:7447"
islands = 2
workers = 1
cert = "certs/h0.pem"
key = "certs/h0.key"
[[host]]
name = "h1"
endpoint = "tls/$net.2:7447"
islands = 2
workers = 1
cert = "certs/h1.pem"
key = "certs/h1.key"
EOF
on() { "$here/sim-hosts.sh" run "$tag" "$@"; }

echo "## Latency, one hop between hosts (Zenoh, TLS, veth), 420 B, half round trip"
on 1 "$selfplan" probe echo "$work/run.toml" --host h1 --seconds 120 >/dev/null 2>&1 &
pids+=("$!")
on 0 "$selfplan" probe ping "$work/run.toml" --host h0 --to h1 --count 5000 --size 420
kill "${pids[0]}" 2>/dev/null || true
echo "## Latency within a host (iceoryx2), 200 genes"
(cd "$root" && cargo bench -q -p selfplan-proto --bench latency 2>/dev/null | grep -iE "iceoryx2|p50|---|\|" | head -8)

echo "## Throughput: 4 islands, 2 workers; 1 host against 2 hosts"
sed 's/max_generations = 2000/max_generations = 1000/; s/max_evaluations = 320000/max_evaluations = 100000000/; s/stop_on_goal = true/stop_on_goal = false/' \
    "$root/scenarios/step-5in.toml" | sed "s#\"../robots/#\"$root/robots/#" >"$work/step.toml"
rate() { python3 -c "import json,sys; p=json.load(open(sys.argv[1])); print(p['modules_simulated']/p['wall_seconds'])" "$1"; }
ratios=()
for ((r = 1; r <= repeats; r++)); do
    on 0 "$selfplan" plan "$work/step.toml" --islands 4 --workers 2 --seed "$r" --out "$work/one.json" --quiet >/dev/null 2>&1 || true
    on 1 "$selfplan" agent "$work/run.toml" --host h1 --wait 60 >/dev/null 2>&1 &
    agent=$!
    on 0 "$selfplan" plan "$work/step.toml" --cluster "$work/run.toml" --seed "$r" --out "$work/two.json" --quiet >/dev/null 2>&1 || true
    wait "$agent" || true
    one=$(rate "$work/one.json")
    two=$(rate "$work/two.json")
    same=$(python3 -c "import json; a=json.load(open('$work/one.json')); b=json.load(open('$work/two.json')); print(a['plan']==b['plan'])")
    ratio=$(python3 -c "print(f'{$two / $one:.3f}')")
    ratios+=("$ratio")
    printf 'seed %d: 1 host %.0f modules/s, 2 hosts %.0f modules/s, ratio %s, same plan %s\n' "$r" "$one" "$two" "$ratio" "$same"
done
python3 -c "import statistics,sys; print('median ratio (2 hosts / 1 host):', statistics.median(map(float, sys.argv[1:])))" "${ratios[@]}"
