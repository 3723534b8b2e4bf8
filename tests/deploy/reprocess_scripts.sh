#!/usr/bin/env bash
# deploy/reprocess/'s scripts under GNU parallel, with a stand-in for `moura reprocess` that keeps a
# station's months as lines of a text "store" and refuses a month out of order (as --month does): every
# station's months run in order, a bad stations list is refused with its line, a failed month stops its
# station (the others go on) with the exit code, and running again takes up at the failed month.
# usage: reprocess_scripts.sh SCRIPTS_DIR
set -euo pipefail
scripts=$1
fail() { echo "FAIL: $*" >&2; exit 1; }
command -v parallel >/dev/null 2>&1 || { echo "skipped: GNU parallel is not installed (Debian: parallel)"; exit 0; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

cat >"$tmp/fake-moura" <<'FAKE'
#!/usr/bin/env bash
# reprocess --config C --journal J --reference R --db DB --month M --report-dir D
set -euo pipefail
[ "$1" = reprocess ] || exit 2
shift
while [ $# -gt 0 ]; do
  case $1 in
    --db) db=$2; shift 2 ;;
    --month) month=$2; shift 2 ;;
    --report-dir) reports=$2; shift 2 ;;
    *) shift 2 ;;
  esac
done
[ -d "$reports" ] || exit 2
touch "$db"
grep -qx "$month" "$db" && exit 0               # a month already processed: nothing to do
last=$(tail -n 1 "$db")
if [ -n "$last" ] && [[ ! "$last" < "$month" ]]; then exit 2; fi
if [ -n "${FAKE_FAIL:-}" ] && [ "$db" = "$FAKE_FAIL" ] && [ "$month" = 2013-02 ]; then
  echo "disk full" >&2
  exit 1
fi
echo "$month" >>"$db"
FAKE
chmod +x "$tmp/fake-moura"
for s in A B C; do
  mkdir -p "$tmp/$s/raw" "$tmp/$s/ref"
  echo "[station]" >"$tmp/$s/station.toml"
  for d in 2013-03-01 2013-01-31 2013-02-01 2013-02-02; do echo x >"$tmp/$s/raw/$s-$d.csv"; done
  echo x >"$tmp/$s/raw/other-2013-04-01.csv"   # another station's file: not a month of this one
  printf '%s %s/station.toml %s/raw %s/ref  # station %s\n' "$s" "$s" "$s" "$s" "$s" >>"$tmp/stations.list"
done
echo "# end" >>"$tmp/stations.list"

export MOURA=$tmp/fake-moura
"$scripts/run-parallel.sh" -j 2 "$tmp/stations.list" "$tmp/out" >"$tmp/run1.log" 2>&1 || fail "run 1: $(cat "$tmp/run1.log")"
for s in A B C; do
  [ "$(cat "$tmp/out/$s/store.sqlite")" = "$(printf '2013-01\n2013-02\n2013-03')" ] ||
    fail "station $s: months $(tr '\n' ' ' <"$tmp/out/$s/store.sqlite")"
  [ "$(wc -l <"$tmp/out/$s/months.tsv")" -eq 3 ] || fail "station $s: months.tsv"
done

# A month that fails stops its station (exit 1 from its task, parallel counts 1), the others finish.
rc=0
FAKE_FAIL=$tmp/out2/B/store.sqlite "$scripts/run-parallel.sh" -j 2 "$tmp/stations.list" "$tmp/out2" \
  >"$tmp/run2.log" 2>&1 || rc=$?
[ $rc -eq 1 ] || fail "one station failed: exit $rc, not 1"
grep -q "station B: month 2013-02 failed (exit 1)" "$tmp/run2.log" || fail "no message: $(cat "$tmp/run2.log")"
[ "$(cat "$tmp/out2/B/store.sqlite")" = 2013-01 ] || fail "B went on past its failed month"
[ "$(wc -l <"$tmp/out2/A/store.sqlite")" -eq 3 ] || fail "A did not finish"
# Again without the failure: B takes up at 2013-02.
"$scripts/run-parallel.sh" "$tmp/stations.list" "$tmp/out2" >/dev/null 2>&1 || fail "run 3"
[ "$(cat "$tmp/out2/B/store.sqlite")" = "$(printf '2013-01\n2013-02\n2013-03')" ] || fail "B did not resume"

# Bad lists and tasks, refused with what is wrong.
echo "D only-two-fields D/raw" >"$tmp/bad.list"
rc=0
"$scripts/reprocess-task.sh" "$tmp/bad.list" 0 "$tmp/out3" 2>"$tmp/err" || rc=$?
{ [ $rc -eq 2 ] && grep -q "expected NAME CONFIG JOURNAL_DIR REFERENCE_DIR" "$tmp/err"; } || fail "bad line: $(cat "$tmp/err")"
rc=0
"$scripts/reprocess-task.sh" "$tmp/stations.list" 3 "$tmp/out3" 2>"$tmp/err" || rc=$?
{ [ $rc -eq 2 ] && grep -q "no station at index 3" "$tmp/err"; } || fail "index past the end: $(cat "$tmp/err")"
mkdir -p "$tmp/E/raw" "$tmp/E/ref" && touch "$tmp/E/station.toml"
rc=0
"$scripts/reprocess-station.sh" E "$tmp/E/station.toml" "$tmp/E/raw" "$tmp/E/ref" "$tmp/out3" 2>"$tmp/err" || rc=$?
{ [ $rc -eq 2 ] && grep -q "no journal files" "$tmp/err"; } || fail "empty journal: $(cat "$tmp/err")"

# The same stations as a Slurm job array on a one-node Slurm of this script's own (its watcher stops it
# should this script be killed; the trap stops it otherwise).
if command -v sbatch >/dev/null 2>&1 && [ -x /usr/sbin/slurmctld ] && [ -x /usr/sbin/munged ]; then
  # slurmctld on port, slurmd on port + 1: service_reprocess_scheduler_test takes 20000 + 4k and + 1, this
  # script + 2 and + 3, so that the two never meet when ctest runs them side by side.
  port=$((20000 + 4 * ($$ % 2000) + 2))
  trap '"$scripts/local-slurm.sh" stop "$tmp/slurm" >/dev/null 2>&1; rm -rf "$tmp"' EXIT
  "$scripts/local-slurm.sh" start "$tmp/slurm" "$port" $$ 120 >"$tmp/slurm.log" 2>&1 ||
    fail "a one-node Slurm does not start: $(cat "$tmp/slurm.log")"
  SLURM_CONF=$tmp/slurm/slurm.conf "$scripts/submit-slurm.sh" --wait --timeout 60 "$tmp/stations.list" "$tmp/out4" \
    >"$tmp/submit.log" 2>&1 || fail "submit-slurm.sh: $(cat "$tmp/submit.log" "$tmp"/out4/moura-reprocess-*.out)"
  for s in A B C; do
    [ "$(cat "$tmp/out4/$s/store.sqlite")" = "$(printf '2013-01\n2013-02\n2013-03')" ] ||
      fail "Slurm, station $s: months $(tr '\n' ' ' <"$tmp/out4/$s/store.sqlite")"
  done
  [ "$(find "$tmp/out4" -name 'moura-reprocess-*_*.out' | wc -l)" -eq 3 ] || fail "not three array tasks"
  # A station's failed month fails the array's wait, naming the count.
  rc=0
  FAKE_FAIL=$tmp/out5/C/store.sqlite SLURM_CONF=$tmp/slurm/slurm.conf \
    "$scripts/submit-slurm.sh" --wait --timeout 60 "$tmp/stations.list" "$tmp/out5" >"$tmp/submit5.log" 2>&1 || rc=$?
  { [ $rc -eq 1 ] && grep -q "1 of 3 stations failed" "$tmp/submit5.log"; } || fail "Slurm, a failed station: exit $rc, $(cat "$tmp/submit5.log")"
  [ "$(cat "$tmp/out5/C/store.sqlite")" = 2013-01 ] || fail "Slurm: C went on past its failed month"
  echo "reprocess scripts: ok (GNU parallel and Slurm)"
else
  echo "reprocess scripts: ok (GNU parallel; Slurm not installed: Debian slurm-wlm, munge)"
fi
