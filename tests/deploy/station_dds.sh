#!/usr/bin/env bash
# deploy/dds/station.xml is a configuration Cyclone DDS accepts and discovers with: a copy on `lo`
# (its non-loopback peers removed, so nothing leaves the host) runs two participants that find
# each other with multicast off, as a station finds its peers.
# usage: station_dds.sh MOURA_BINARY STATION_XML DOMAIN_ID
set -euo pipefail
moura=$1 xml=$2 domain=$3
fail() { echo "FAIL: $*" >&2; exit 1; }
tmp=$(mktemp -d)
pid=""
trap '[ -n "$pid" ] && kill "$pid" 2>/dev/null; rm -rf "$tmp"' EXIT

sed -E -e 's/<NetworkInterface name="[^"]*"/<NetworkInterface name="lo"/' \
       -e '/<Peer Address="127\.0\.0\.1"/b' -e '/<Peer Address=/d' "$xml" > "$tmp/dds.xml"
# Loopback only, or no participant is started.
grep -q '<NetworkInterface name="lo"/>' "$tmp/dds.xml" || fail "the copy does not name lo"
[ "$(grep -c '<NetworkInterface ' "$tmp/dds.xml")" -eq 1 ] || fail "the copy names more than one interface"
if grep '<Peer Address=' "$tmp/dds.xml" | grep -vq '127\.0\.0\.1'; then fail "the copy keeps a non-loopback peer"; fi
grep -q '<Peer Address="127.0.0.1"/>' "$tmp/dds.xml" || fail "the template has no loopback peer for local monitors"

uri="file://$tmp/dds.xml"
timeout 20 "$moura" monitor --topic Health --duration 6 --domain "$domain" --dds-config "$uri" \
  > "$tmp/reader.out" 2> "$tmp/reader.err" &
pid=$!
sleep 1
timeout 20 "$moura" monitor --list --duration 3 --domain "$domain" --dds-config "$uri" \
  > "$tmp/list.out" 2> "$tmp/list.err" || { cat "$tmp/list.err"; fail "moura monitor --list with the template"; }
cat "$tmp/list.out"
if grep -q 'config:' "$tmp/list.err" "$tmp/reader.err"; then cat "$tmp/list.err" "$tmp/reader.err"; fail "Cyclone DDS warns about the configuration"; fi
grep -qE '^  reader +Health +moura::Health' "$tmp/list.out" || fail "the other participant's Health reader was not discovered"
wait "$pid" || { cat "$tmp/reader.err"; pid=""; fail "the Health monitor with the template"; }
pid=""
echo "station_dds: ok"
