#!/usr/bin/env bash
# The systemd unit passes `systemd-analyze verify`, and it says what the issue asks of it.
# usage: unit_verify.sh UNIT MOURA_BINARY
# verify needs ExecStart's binary to exist: a copy of the unit runs the given binary instead of
# /usr/bin/moura. systemd-analyze exits 0 on an unknown key or a bad value (it warns and ignores the
# line), so any line it prints about this unit is an error too; lines about other units on the
# machine are the machine's, not ours. A copy with a misspelt key must be caught (the check checks).
set -euo pipefail
unit=$1 moura=$2
fail() { echo "FAIL: $*" >&2; exit 1; }
[ -x "$moura" ] || fail "$moura is not an executable"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

sed "s#^ExecStart=/usr/bin/moura #ExecStart=$moura #" "$unit" > "$tmp/moura.service"
grep -q "^ExecStart=$moura serve --config " "$tmp/moura.service" || fail "ExecStart is not /usr/bin/moura serve --config ..."

verify() {  # prints the complaints about $1; fails when there are any
  local out rc=0
  out=$(cd "$tmp" && timeout 60 systemd-analyze verify --man=no "$1" 2>&1) || rc=$?
  [ -n "$out" ] && echo "$out"
  [ "$rc" -eq 0 ] || return 1
  ! grep -qF "$(basename "$1" .service)" <<<"$out"
}
verify "$tmp/moura.service" || fail "systemd-analyze verify complains about the unit"

sed 's/^ProtectSystem=/ProtectSytsem=/' "$tmp/moura.service" > "$tmp/misspelt.service"
if verify "$tmp/misspelt.service" >/dev/null; then fail "a misspelt key is not caught: the check checks nothing"; fi

# What the issue asks of the unit (a setting dropped by an edit is caught here).
# shellcheck disable=SC2016  # $MAINPID is systemd's, not the shell's
for setting in Type=notify NotifyAccess=main WatchdogSec=30 Restart=on-failure RestartPreventExitStatus=2 \
               StartLimitIntervalSec=600 StartLimitBurst=5 User=moura Group=moura SupplementaryGroups=dialout \
               StateDirectory=moura WorkingDirectory=/var/lib/moura ProtectSystem=strict \
               ReadWritePaths=/var/lib/moura PrivateTmp=yes NoNewPrivileges=yes ProtectHome=yes \
               "RestrictAddressFamilies=AF_UNIX AF_INET AF_INET6 AF_NETLINK" KillSignal=SIGTERM \
               'ExecReload=/bin/kill -HUP $MAINPID'; do
  grep -qxF "$setting" "$tmp/moura.service" || fail "the unit lacks '$setting'"
done
grep -qE '^PrivateDevices=(yes|true)' "$tmp/moura.service" && fail "PrivateDevices= would hide the serial device"
echo "unit_verify: ok"
