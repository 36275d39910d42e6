#!/usr/bin/env bash
# Makes the TLS material of a run: one certificate authority, and for each host a key and a
# certificate signed by it (usable to listen and to connect, as Zenoh's mutual TLS needs).
#
#   deploy/make-certs.sh OUTDIR HOST [HOST ...]
#
# Writes OUTDIR/ca.pem, OUTDIR/ca.key (keep it off the hosts), OUTDIR/HOST.pem, OUTDIR/HOST.key,
# and OUTDIR/run.key, the run's shared key (32 random bytes in hex): every message between hosts
# is tagged with it (HMAC-SHA256), so a peer that holds some trusted certificate but not this
# key is refused. Copy ca.pem, run.key and each host's own pair to that host.
# Copy ca.pem and each host's own pair to that host. Keys are EC P-256, certificates valid
# for 825 days; a host's name goes into its certificate (CN and DNS name), though peers are
# accepted for being signed by the run's CA (the run file's hosts are addressed by IP).
set -euo pipefail
if [ $# -lt 2 ]; then
    echo "usage: $0 OUTDIR HOST [HOST ...]" >&2
    exit 2
fi
out=$1
shift
command -v openssl >/dev/null || { echo "$0: openssl is needed" >&2; exit 2; }
mkdir -p "$out"
umask 077
if [ ! -f "$out/ca.pem" ]; then
    openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$out/ca.key" 2>/dev/null
    openssl req -x509 -new -key "$out/ca.key" -sha256 -days 825 -subj "/CN=selfplan run CA" \
        -addext "basicConstraints=critical,CA:TRUE" \
        -addext "keyUsage=critical,keyCertSign,cRLSign" \
        -out "$out/ca.pem" 2>/dev/null
fi
if [ ! -f "$out/run.key" ]; then
    openssl rand -hex 32 > "$out/run.key"
fi
for host in "$@"; do
    key="$out/$host.key" crt="$out/$host.pem" csr="$out/$host.csr" ext="$out/$host.ext"
    openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$key" 2>/dev/null
    openssl req -new -key "$key" -subj "/CN=$host" -out "$csr" 2>/dev/null
    cat > "$ext" <<EXT
basicConstraints=critical,CA:FALSE
keyUsage=critical,digitalSignature,keyEncipherment
extendedKeyUsage=serverAuth,clientAuth
subjectAltName=DNS:$host
EXT
    openssl x509 -req -in "$csr" -CA "$out/ca.pem" -CAkey "$out/ca.key" -CAcreateserial \
        -days 825 -sha256 -extfile "$ext" -out "$crt" 2>/dev/null
    rm -f "$csr" "$ext"
done
rm -f "$out/ca.srl"
chmod 644 "$out"/*.pem
echo "certificates for $* in $out"
