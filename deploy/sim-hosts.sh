#!/usr/bin/env bash
# Simulated hosts on one machine, for deploy/local-cluster.sh and the end-to-end tests. Needs root.
#
#   sim-hosts.sh up TAG N        make N hosts; prints the subnet prefix (hosts are PREFIX.1 ...)
#   sim-hosts.sh run TAG K CMD.. run CMD on host K, with its own /dev/shm and /tmp/iceoryx2
#   sim-hosts.sh cut TAG K       take host K's link down (it keeps running, unreachable)
#   sim-hosts.sh mend TAG K      bring it back up
#   sim-hosts.sh kill TAG K      kill every process of host K (the host is lost)
#   sim-hosts.sh down TAG        kill everything on the hosts and delete every namespace of TAG
#
# Host K is the network namespace TAG-hK with eth0 at PREFIX.(K+1)/24, joined by a veth link to
# a bridge in the switch namespace TAG-sw. TAG: 1 to 8 letters or digits. Each process started
# with `run` gets a private mount namespace with fresh tmpfs mounts on /dev/shm and
# /tmp/iceoryx2, so the hosts' iceoryx2 worlds are apart as on separate machines.
set -euo pipefail

die() {
    echo "sim-hosts.sh: $*" >&2
    exit 2
}
[ $# -ge 2 ] || die "usage: sim-hosts.sh up|run|cut|mend|kill|down TAG ..."
cmd=$1
tag=$2
shift 2
case $tag in '' | *[!a-zA-Z0-9]*) die "TAG must be letters and digits" ;; esac
[ ${#tag} -le 8 ] || die "TAG must be at most 8 characters"
[ "$(id -u)" -eq 0 ] || die "needs root (network namespaces and mounts)"

host_index() {
    case ${1:-} in '' | *[!0-9]*) die "K must be a host number" ;; esac
    echo "$1"
}

case $cmd in
up)
    n=$(host_index "${1:-}")
    [ "$n" -ge 1 ] && [ "$n" -le 200 ] || die "N must be 1 to 200"
    # The subnet from the tag, so that two sets of hosts do not share one.
    x=$(($(printf '%s' "$tag" | cksum | cut -d' ' -f1) % 250 + 1))
    prefix="10.231.$x"
    sw="$tag-sw"
    if ! ip netns add "$sw" 2>/dev/null; then
        die "cannot make network namespace $sw (it exists, or namespaces are not available here)"
    fi
    trap 'ip netns delete "$sw" 2>/dev/null; for ((j = 0; j < n; j++)); do ip netns delete "$tag-h$j" 2>/dev/null; done' ERR
    ip -n "$sw" link add br0 type bridge
    ip -n "$sw" link set br0 up
    for ((k = 0; k < n; k++)); do
        ns="$tag-h$k"
        ip netns add "$ns"
        ip -n "$ns" link set lo up
        ip link add "$tag-v$k" netns "$sw" type veth peer name eth0 netns "$ns"
        ip -n "$sw" link set "$tag-v$k" master br0 up
        ip -n "$ns" addr add "$prefix.$((k + 1))/24" dev eth0
        ip -n "$ns" link set eth0 up
    done
    echo "$prefix"
    ;;
run)
    k=$(host_index "${1:-}")
    shift
    [ $# -ge 1 ] || die "run: no command"
    exec ip netns exec "$tag-h$k" unshare --mount --propagation private sh -c \
        'mount -t tmpfs -o mode=1777 tmpfs /dev/shm && mkdir -p /tmp/iceoryx2 && mount -t tmpfs -o mode=1777 tmpfs /tmp/iceoryx2 && exec "$@"' \
        sh "$@"
    ;;
cut | mend)
    k=$(host_index "${1:-}")
    state=down
    [ "$cmd" = mend ] && state=up
    ip -n "$tag-sw" link set "$tag-v$k" "$state"
    ;;
kill)
    k=$(host_index "${1:-}")
    ip netns pids "$tag-h$k" 2>/dev/null | xargs -r kill -9 2>/dev/null || true
    ;;
down)
    for ns in $(ip netns list | awk '{print $1}' | grep -E "^$tag-(sw|h[0-9]+)$" || true); do
        ip netns pids "$ns" 2>/dev/null | xargs -r kill -9 2>/dev/null || true
    done
    sleep 0.2
    for ns in $(ip netns list | awk '{print $1}' | grep -E "^$tag-(sw|h[0-9]+)$" || true); do
        ip netns delete "$ns" 2>/dev/null || true
    done
    ;;
*)
    die "unknown command $cmd"
    ;;
esac
