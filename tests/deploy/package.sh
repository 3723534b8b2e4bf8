#!/usr/bin/env bash
# The Debian package: cpack builds it from the build tree; it holds the FHS files with the
# conffiles and maintainer scripts; the binary and the configuration in it work; dpkg installs,
# upgrades (keeping an edited conffile) and purges it.
# usage: package.sh BUILD_DIR VERSION [CPACK]
#
# dpkg runs against a throwaway root (dpkg --root, its own database), never the running system: the
# maintainer scripts run on this host with DPKG_ROOT set (--force-script-chrootless) and touch only
# that root; a systemctl on PATH that fails the test, and the host's user database compared before
# and after, check that they do. The library dependencies are not installed in that root
# (--force-depends): the binary is run from it with the host's libraries. Without root, or without
# dpkg, that part is skipped and said so; the rest (build, contents, extracted binary) always runs.
set -euo pipefail
build=$1 version=$2 cpack=${3:-cpack}
here=$(cd "$(dirname "$0")" && pwd)
source_dir=$(cd "$here/../.." && pwd)
fail() { echo "FAIL: $*" >&2; exit 1; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

# 1. Build it (the install rules and the CPack configuration of the build tree).
pack() {  # pack OUTDIR [cpack -D options]: the path of the one .deb made
  local out=$1; shift
  (cd "$build" && timeout 300 "$cpack" -G DEB -B "$out" "$@") > "$out.log" 2>&1 || { cat "$out.log" >&2; fail "cpack -G DEB"; }
  local debs=("$out"/moura_*.deb)
  if [ ${#debs[@]} -ne 1 ] || [ ! -f "${debs[0]}" ]; then fail "cpack made no single moura_*.deb in $out"; fi
  echo "${debs[0]}"
}
deb=$(pack "$tmp/pkg")
echo "package: $deb"

# 2. Its control data.
info=$(dpkg-deb -I "$deb")
field() { dpkg-deb -f "$deb" "$1"; }
[ "$(field Package)" = moura ] || fail "Package: $(field Package)"
[ "$(field Version)" = "$version" ] || fail "Version: $(field Version), not $version"
[ "$(field Section)" = science ] || fail "Section: $(field Section)"
[ -n "$(field Maintainer)" ] || fail "no Maintainer"
grep -q 'libc6' <<<"$(field Depends)" || fail "Depends has no library dependencies (dpkg-shlibdeps): $(field Depends)"
grep -q 'ca-certificates' <<<"$(field Depends)" || fail "Depends lacks ca-certificates (the reference's https): $(field Depends)"
for f in conffiles postinst prerm postrm; do grep -qE "^ +[0-9]+ bytes, +[0-9]+ lines +[* ] +$f\b" <<<"$info" || fail "no $f in the control archive"; done
dpkg-deb --ctrl-tarfile "$deb" | tar -x -C "$tmp" ./conffiles
diff <(printf '/etc/moura/station.toml\n/etc/moura/dds.xml\n') "$tmp/conffiles" || fail "conffiles"

# 3. Its files, at their FHS paths.
listing=$(dpkg-deb -c "$deb")
contents=$(awk '{print $6}' <<<"$listing")
for f in ./usr/bin/moura ./usr/lib/moura/moura-daemon.so ./usr/share/moura/idl/moura.idl ./etc/moura/station.toml ./etc/moura/dds.xml \
         ./usr/lib/systemd/system/moura.service ./usr/lib/sysusers.d/moura.conf \
         ./usr/share/doc/moura/README.md ./usr/share/doc/moura/operations.md \
         ./usr/share/doc/moura/examples/station.toml ./usr/share/doc/moura/examples/moura-qm.toml \
         ./usr/share/doc/moura/examples/station.xml ./usr/share/doc/moura/examples/loopback.xml; do
  grep -qxF "$f" <<<"$contents" || fail "the package lacks $f"
done
grep -q '^-rwxr-xr-x root/root .* \./usr/bin/moura$' <<<"$listing" || fail "usr/bin/moura is not root-owned 0755"

# 4. Extracted: the binary runs, the configuration passes its check, the unit verifies. With the
# package's prefix /usr, the installed unit and configuration are the source tree's, byte for byte.
dpkg-deb -x "$deb" "$tmp/x"
got=$(timeout 10 "$tmp/x/usr/bin/moura" --version) || fail "usr/bin/moura --version"
[ "$got" = "moura $version" ] || fail "usr/bin/moura --version says '$got'"
timeout 30 "$tmp/x/usr/bin/moura" config check "$tmp/x/etc/moura/station.toml" > /dev/null || fail "config check of etc/moura/station.toml"
# The daemon's subcommands are in the module, which the front end finds at ../lib/moura/ from itself.
timeout 30 "$tmp/x/usr/bin/moura" --help > "$tmp/help.txt" || fail "usr/bin/moura --help (the module, usr/lib/moura/moura-daemon.so)"
grep -q '^  serve ' "$tmp/help.txt" || fail "usr/bin/moura --help lists no serve: $(cat "$tmp/help.txt")"
timeout 30 "$tmp/x/usr/bin/moura" store dump --help > /dev/null || fail "usr/bin/moura store dump --help (the module)"
cmp "$tmp/x/etc/moura/station.toml" "$source_dir/config/station.toml" || fail "etc/moura/station.toml is not config/station.toml"
cmp "$tmp/x/etc/moura/dds.xml" "$source_dir/deploy/dds/station.xml" || fail "etc/moura/dds.xml is not deploy/dds/station.xml"
cmp "$tmp/x/usr/lib/systemd/system/moura.service" "$source_dir/deploy/systemd/moura.service" || fail "the unit was rewritten"
"$here/unit_verify.sh" "$tmp/x/usr/lib/systemd/system/moura.service" "$tmp/x/usr/bin/moura" > /dev/null || fail "the packaged unit does not verify"
echo "package: contents, moura --version, config check, the module, unit verify: ok"

# 5. dpkg: install, upgrade, purge in a throwaway root.
if [ "$(id -u)" -ne 0 ] || ! command -v dpkg > /dev/null || ! command -v systemd-sysusers > /dev/null; then
  echo "package: dpkg install into a throwaway root skipped (needs root, dpkg and systemd-sysusers)"
  exit 0
fi
root="$tmp/root"
mkdir -p "$root/var/lib/dpkg/info" "$root/var/lib/dpkg/updates" "$root/var/lib/dpkg/triggers" "$root/etc" "$tmp/shim"
touch "$root/var/lib/dpkg/status" "$root/var/lib/dpkg/available"
printf '#!/bin/sh\necho "systemctl $*" >> "%s/systemctl-called"\nexit 1\n' "$tmp" > "$tmp/shim/systemctl"
chmod 755 "$tmp/shim/systemctl"
host_users=$(getent passwd moura || true)
rootdpkg() {
  PATH="$tmp/shim:$PATH" timeout 120 dpkg --root="$root" --log="$tmp/dpkg.log" --force-script-chrootless \
    --force-depends --force-confold "$@" > "$tmp/dpkg.out" 2>&1 || { cat "$tmp/dpkg.out"; fail "dpkg $*"; }
}
status() { dpkg-query --admindir="$root/var/lib/dpkg" -W -f='${Status} ${Version}' moura 2>/dev/null || true; }

rootdpkg -i "$deb"
[ "$(status)" = "install ok installed $version" ] || fail "after dpkg -i: '$(status)'"
grep -q '^moura:x:[0-9]*:[0-9]*:.*:/var/lib/moura:/usr/sbin/nologin$' "$root/etc/passwd" || fail "postinst made no moura user in the root"
grep -q '^moura:' "$root/etc/group" || fail "postinst made no moura group in the root"
grep -q 'not started' "$tmp/dpkg.out" || fail "postinst does not say that the service is not started"
[ "$(timeout 10 "$root/usr/bin/moura" --version)" = "moura $version" ] || fail "the installed moura --version"
timeout 30 "$root/usr/bin/moura" store dump --help > /dev/null || fail "the installed moura store dump --help (the module)"

# An upgrade keeps the operator's edit of a conffile.
echo '# edited by the operator' >> "$root/etc/moura/station.toml"
deb2=$(pack "$tmp/pkg2" -D CPACK_PACKAGE_VERSION="$version+test1")
rootdpkg -i "$deb2"
[ "$(status)" = "install ok installed $version+test1" ] || fail "after the upgrade: '$(status)'"
[ "$(tail -n 1 "$root/etc/moura/station.toml")" = '# edited by the operator' ] || fail "the upgrade overwrote the edited station.toml"

rootdpkg --purge moura
[ -z "$(status)" ] || [ "$(status)" = "unknown ok not-installed " ] || fail "after purge: '$(status)'"
[ ! -e "$root/usr/bin/moura" ] || fail "purge left usr/bin/moura"
[ ! -e "$root/usr/lib/moura/moura-daemon.so" ] || fail "purge left usr/lib/moura/moura-daemon.so"
[ ! -e "$root/etc/moura/station.toml" ] || fail "purge left the conffile"
grep -q '^moura:' "$root/etc/passwd" || fail "purge removed the moura user (its files may remain: it must stay)"

[ ! -e "$tmp/systemctl-called" ] || fail "a maintainer script ran systemctl with DPKG_ROOT set: $(cat "$tmp/systemctl-called")"
[ "$(getent passwd moura || true)" = "$host_users" ] || fail "the maintainer scripts changed this host's users"
echo "package: dpkg install, upgrade keeping an edited conffile, purge (throwaway root): ok"
