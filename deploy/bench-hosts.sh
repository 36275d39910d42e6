#!/usr/bin/env bash
# The multi-host figures of BENCHMARKS.md, on 2 simulated hosts (deploy/sim-hosts.sh). Needs root.
#
#   sudo deploy/bench-hosts.sh [REPEATS]
#
# 1. Latency of one Zenoh hop between the hosts, over the veth links with mutual TLS: `selfplan
#    probe ping` against `probe echo`, a 420-byte payload (a 200-gene migrant as the bridge puts
#    it), half the round trip; then iceoryx2 within a host (`cargo bench -p selfplan-proto --bench
#    latency`, the same 200 genes) for comparison.
# 2. Evaluation throughput (simulated modules per second of wall time, start-up included) of the
#    same 4 islands and 2 sim-workers: 1 host, against 2 hosts of 2 islands and 1 worker each,
#    step-5in for 30 s of wall time (a fixed number of generations would end with one host's
#    islands done and its worker idle while the other's finish), deterministic then
#    asynchronous, REPEATS seeds (default 3), each pair run back to back; the ratios and their
#    median.
# 3. Migration latency of whole migrations in those 2-host runs, from the islands' logs: the
#    sending island's `sent` to the receiving island's `arrived` (one clock: one machine), for
#    the edges within a host against those between hosts.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/.." && pwd)
repeats=${1:-3}
modes=${MODES:-deterministic async}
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
run_key = "certs/run.key"
[[host]]
name = "h0"
endpoint = "quic/$net.1:7447"
islands = 2
workers = 1
cert = "certs/h0.pem"
key = "certs/h0.key"
[[host]]
name = "h1"
endpoint = "quic/$net.2:7447"
islands = 2
workers = 1
cert = "certs/h1.pem"
key = "certs/h1.key"
EOF
on() { "$here/sim-hosts.sh" run "$tag" "$@"; }

echo "## Latency, one hop between hosts (Zenoh, QUIC/TLS, veth), 420 B, half round trip"
on 1 "$selfplan" probe echo "$work/run.toml" --host h1 --seconds 120 >/dev/null 2>&1 &
pids+=("$!")
on 0 "$selfplan" probe ping "$work/run.toml" --host h0 --to h1 --count 5000 --size 420
"$here/sim-hosts.sh" kill "$tag" 1
echo "## Latency within a host (iceoryx2), 200 genes"
(cd "$root" && cargo bench -q -p selfplan-proto --bench latency 2>/dev/null | grep -iE "iceoryx2|p50|---|\|" | head -8)

echo "## Throughput: 4 islands, 2 workers; 1 host against 2 hosts"
sed 's/max_generations = 2000/max_generations = 1000000/; s/max_evaluations = 320000/max_evaluations = 1000000000/; s/stop_on_goal = true/stop_on_goal = false\nmax_wall_seconds = 30.0/' \
    "$root/scenarios/step-5in.toml" | sed "s#\"../robots/#\"$root/robots/#" >"$work/step.toml"
rate() { python3 -c "import json,sys; p=json.load(open(sys.argv[1])); print(p['modules_simulated']/p['wall_seconds'])" "$1"; }
for mode in $modes; do
    flag=()
    [ "$mode" = async ] && flag=(--async)
    ratios=()
    for ((r = 1; r <= repeats; r++)); do
        rm -rf "$work/one.json" "$work/two.json" "$work/log-$mode-$r"
        mkdir -p "$work/log-$mode-$r"
        on 0 "$selfplan" plan "$work/step.toml" --islands 4 --workers 2 --seed "$r" "${flag[@]}" --out "$work/one.json" --quiet >/dev/null 2>"$work/one.err" || true
        on 1 "$selfplan" agent "$work/run.toml" --host h1 --wait 60 >/dev/null 2>"$work/agent.err" &
        agent=$!
        on 0 "$selfplan" plan "$work/step.toml" --cluster "$work/run.toml" --seed "$r" "${flag[@]}" --log "$work/log-$mode-$r" --out "$work/two.json" --quiet >/dev/null 2>"$work/two.err" || true
        wait "$agent" || true
        for f in one two; do
            [ -f "$work/$f.json" ] || { echo "$0: the $f-host run failed:" >&2; cat "$work/$f.err" "$work/agent.err" >&2; exit 1; }
        done
        one=$(rate "$work/one.json")
        two=$(rate "$work/two.json")
        same=$(python3 -c "import json; a=json.load(open('$work/one.json')); b=json.load(open('$work/two.json')); print(a['plan']==b['plan'])")
        ratio=$(python3 -c "print(f'{$two / $one:.3f}')")
        ratios+=("$ratio")
        printf '%s seed %d: 1 host %.0f modules/s, 2 hosts %.0f modules/s, ratio %s, same plan %s\n' "$mode" "$r" "$one" "$two" "$ratio" "$same"
    done
    python3 -c "import statistics,sys; print(sys.argv[1], 'median ratio (2 hosts / 1 host):', statistics.median(map(float, sys.argv[2:])))" "$mode" "${ratios[@]}"
done

echo "## Migration latency in those 2-host runs: sent (island log) to arrived at the receiving island"
python3 - "$work" <<'PY'
import glob, json, sys, statistics
work = sys.argv[1]
local, remote = [], []
host = lambda i: 0 if i < 2 else 1          # islands 0, 1 on h0; 2, 3 on h1
for d in glob.glob(f"{work}/log-deterministic-*") + glob.glob(f"{work}/log-async-*"):
    sent, arrived = {}, {}
    for f in glob.glob(f"{d}/island-*.jsonl"):
        for line in open(f):
            e = json.loads(line)
            k = (e.get("from"), e.get("to"), e.get("generation"), e.get("rank"))
            if e["event"] == "sent":
                sent[k] = e["t_us"]
            elif e["event"] == "arrived":
                arrived[k] = e["t_us"]
    for k, t in sent.items():
        if k in arrived:
            (local if host(k[0]) == host(k[1]) else remote).append(arrived[k] - t)
def q(xs, p):
    xs = sorted(xs)
    return xs[round((len(xs) - 1) * p)]
for name, xs in (("within a host (iceoryx2)", local), ("between hosts (iceoryx2 + bridge + Zenoh/QUIC/veth + bridge + iceoryx2)", remote)):
    print(f"{name}: {len(xs)} migrants, p50 {q(xs, 0.5)} us, p99 {q(xs, 0.99)} us")
PY
