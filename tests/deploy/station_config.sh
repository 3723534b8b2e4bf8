#!/usr/bin/env bash
# config/station.toml passes `moura config check`, keeps all state under /var/lib/moura, reads its DDS
# configuration from /etc/moura/dds.xml, and carries the instrument of config/moura-qm.toml unchanged.
# usage: station_config.sh MOURA_BINARY STATION_TOML QM_TOML
set -euo pipefail
moura=$1 station=$2 qm=$3
fail() { echo "FAIL: $*" >&2; exit 1; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

timeout 30 "$moura" config check "$station" > "$tmp/station.eff" || fail "moura config check $station"
timeout 30 "$moura" config check "$qm" > "$tmp/qm.eff" || fail "moura config check $qm"

# One top-level section of the effective configuration, with its indented sub-tables.
section() { awk -v want="[$1]" '/^\[/ { on = ($0 == want) } on' "$2"; }
expect() {  # expect SECTION LINE
  section "$1" "$tmp/station.eff" | grep -qxF "$2" || fail "[$1] lacks: $2"
}
expect store "path = '/var/lib/moura/moura.db'"
expect store "raw_dir = '/var/lib/moura/raw'"
expect report "dir = '/var/lib/moura/reports'"
expect dds "config = 'file:///etc/moura/dds.xml'"
expect input "kind = 'serial'"

for s in instrument sensor1 sensor2 tilt orientation frame_check; do
  diff <(section "$s" "$tmp/qm.eff") <(section "$s" "$tmp/station.eff") ||
    fail "[$s] of $station differs from $qm"
done
echo "station_config: ok"
