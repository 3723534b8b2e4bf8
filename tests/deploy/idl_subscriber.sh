#!/usr/bin/env bash
# An independent subscriber built from the *installed* IDL receives moura's samples: `cmake --install`
# into a temporary prefix, idlc on <prefix>/share/moura/idl/moura.idl, a C client compiled against
# Cyclone DDS alone, then the real `moura serve` (simulated instrument, loopback) publishing to it.
# usage: idl_subscriber.sh BUILD_DIR SOURCE_DIR DOMAIN_ID
set -euo pipefail
build=$1 src=$2 domain=$3
fail() { echo "FAIL: $*" >&2; exit 1; }
tmp=$(mktemp -d)
pid=""
trap '[ -n "$pid" ] && kill -9 "$pid" 2>/dev/null; rm -rf "$tmp"' EXIT

cmake --install "$build" --prefix "$tmp/prefix" > "$tmp/install.log" || { cat "$tmp/install.log"; fail "cmake --install"; }
idl="$tmp/prefix/share/moura/idl/moura.idl"
[ -f "$idl" ] || fail "the IDL is not installed at share/moura/idl/moura.idl"
mkdir "$tmp/client"
(cd "$tmp/client" && idlc "$idl") || fail "idlc on the installed IDL"
cc -std=c11 -O1 -o "$tmp/client/subscriber" -I"$tmp/client" "$src/tests/deploy/idl_subscriber.c" "$tmp/client/moura.c" -lddsc \
  || fail "the client does not build from the installed IDL"

# The station: the shipped calibration, the simulator at 10x, nothing fetched (a closed loopback port).
cat "$src/config/moura-qm.toml" > "$tmp/station.toml"
cat >> "$tmp/station.toml" <<TOML
[station]
name = "IDL-TEST"
[dds]
domain_id = $domain
[store]
path = "$tmp/moura.db"
raw_dir = "$tmp/raw"
[report]
enabled = false
[reference]
base_url = "http://127.0.0.1:9/GIN_V1"
attempts = 1
[input]
kind = "simulator"
speed = 10
TOML
export CYCLONEDDS_URI="file://$src/deploy/dds/loopback.xml"
timeout 60 "$tmp/prefix/bin/moura" serve --config "$tmp/station.toml" > "$tmp/serve.out" 2> "$tmp/serve.err" &
pid=$!
timeout 40 "$tmp/client/subscriber" "$domain" 20 30 > "$tmp/samples.txt" || { cat "$tmp/serve.err"; fail "the client received fewer than 20 samples"; }
kill -TERM "$pid"; rc=0; wait "$pid" || rc=$?; pid=""
[ "$rc" -eq 0 ] || { cat "$tmp/serve.err"; fail "moura serve did not stop cleanly (exit status $rc)"; }
head -3 "$tmp/samples.txt"
[ "$(wc -l < "$tmp/samples.txt")" -eq 20 ] || fail "expected 20 lines"
awk '$1 != "IDL-TEST" { exit 1 }' "$tmp/samples.txt" || fail "a sample of another station"
# The samples hold the field: sensor 1's north component near the synthetic main field's 25 900 nT.
awk '{ if ($4 < 25000 || $4 > 27000) exit 1 }' "$tmp/samples.txt" || fail "B1 north is not the simulated field"
echo "idl_subscriber: ok"
