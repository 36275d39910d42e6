#!/usr/bin/env bash
# Runs a plan across HOSTS simulated hosts on this one machine, and exits with the coordinator's
# exit code.
#
#   sudo deploy/local-cluster.sh HOSTS SCENARIO [selfplan plan flags]
#   e.g. sudo deploy/local-cluster.sh 2 scenarios/step-5in.toml --seed 1 --out plan.json
#
# Each simulated host is its own network namespace, joined to the others by a veth link to a
# switch namespace (one subnet, 10.231.X.0/24), and each of its processes gets private tmpfs
# mounts on /dev/shm and /tmp/iceoryx2, so the hosts' iceoryx2 worlds are apart as on separate
# machines (deploy/sim-hosts.sh makes them). Host 0 runs the coordinator (`selfplan plan SCENARIO --cluster RUN.toml ...`), the
# others `selfplan agent`. The run's TLS material (a CA and a certificate per host) is made
# fresh with deploy/make-certs.sh. Everything the script made (namespaces, links, files) is
# removed when it exits, however it exits.
#
# Environment: ISLANDS (per host, default 2), WORKERS (per host, default 1), SELFPLAN (the
# binary, default target/release/selfplan, built if missing), KEEP_LOGS=1 (print where the
# agents' logs are and keep them).
set -euo pipefail

usage() {
    echo "usage: $0 HOSTS SCENARIO [selfplan plan flags]" >&2
    exit 2
}
[ $# -ge 2 ] || usage
hosts=$1
scenario=$2
shift 2
case $hosts in '' | *[!0-9]*) usage ;; esac
if [ "$hosts" -lt 1 ] || [ "$hosts" -gt 200 ]; then
    echo "$0: HOSTS must be 1 to 200" >&2
    exit 2
fi
[ -f "$scenario" ] || { echo "$0: no scenario file $scenario" >&2; exit 2; }
if [ "$(id -u)" -ne 0 ]; then
    echo "$0: needs root (network namespaces and mounts)" >&2
    exit 2
fi
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/.." && pwd)
islands=${ISLANDS:-2}
workers=${WORKERS:-1}
selfplan=${SELFPLAN:-$root/target/release/selfplan}
if [ ! -x "$selfplan" ]; then
    echo "$0: building $selfplan" >&2
    (cd "$root" && cargo build --release --bin selfplan >&2)
fi

tag="lc$(($$ % 1000000))"
work=$(mktemp -d "/tmp/selfplan-cluster-$tag-XXXX")
agents=()
made=0

cleanup() {
    local rc=$?
    for pid in "${agents[@]}"; do
        kill "$pid" 2>/dev/null || true
    done
    for pid in "${agents[@]}"; do
        wait "$pid" 2>/dev/null || true
    done
    [ "$made" = 1 ] && "$here/sim-hosts.sh" down "$tag"
    if [ "${KEEP_LOGS:-0}" = 1 ]; then
        echo "$0: logs kept in $work" >&2
    else
        rm -rf "$work"
    fi
    exit $rc
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

made=1
net=$("$here/sim-hosts.sh" up "$tag" "$hosts")

# TLS material and the run file.
names=()
for ((k = 0; k < hosts; k++)); do names+=("h$k"); done
"$here/make-certs.sh" "$work/certs" "${names[@]}" >/dev/null
run="$work/run.toml"
{
    echo "# Made by deploy/local-cluster.sh"
    echo "lease_ms = 1000"
    echo "grace_s = 10"
    echo "[tls]"
    echo "ca = \"certs/ca.pem\""
    echo "run_key = \"certs/run.key\""
    for ((k = 0; k < hosts; k++)); do
        echo "[[host]]"
        echo "name = \"h$k\""
        echo "endpoint = \"quic/$net.$((k + 1)):7447\""
        echo "islands = $islands"
        echo "workers = $workers"
        echo "cert = \"certs/h$k.pem\""
        echo "key = \"certs/h$k.key\""
    done
} >"$run"

on_host() {
    "$here/sim-hosts.sh" run "$tag" "$@"
}

for ((k = 1; k < hosts; k++)); do
    on_host "$k" "$selfplan" agent "$run" --host "h$k" --wait 120 >"$work/agent-h$k.log" 2>&1 &
    agents+=("$!")
done
set +e
on_host 0 "$selfplan" plan "$scenario" --cluster "$run" "$@"
rc=$?
set -e
# The agents exit once the coordinator shuts the run down.
for pid in "${agents[@]}"; do
    for _ in $(seq 1 100); do
        kill -0 "$pid" 2>/dev/null || break
        sleep 0.1
    done
done
if [ $rc -gt 1 ]; then
    for ((k = 1; k < hosts; k++)); do
        echo "--- agent h$k:" >&2
        tail -n 20 "$work/agent-h$k.log" >&2 || true
    done
fi
exit $rc
