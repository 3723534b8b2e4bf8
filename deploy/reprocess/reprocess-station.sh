#!/usr/bin/env bash
# One station's reprocessing: its raw journal's months in order, each through `moura reprocess --month`
# (docs/reprocess.md), into OUT/<station>/store.sqlite with its reports in OUT/<station>/reports.
#
#   reprocess-station.sh NAME CONFIG JOURNAL_DIR REFERENCE_DIR OUT
#
# The months are those of the journal's day files <NAME>-YYYY-MM-DD.csv. A month the store already holds is
# a no-op of `moura reprocess`, so running this again after a failure takes up where it stopped. Stops at
# the first month that fails, with its exit code. Each month's wall time goes to OUT/<station>/months.tsv.
# MOURA: the moura executable (default: moura on PATH). MOURA_REPROCESS_ARGS: more arguments for every
# month's run (e.g. --no-reports).
set -euo pipefail

if [ $# -ne 5 ]; then
  echo "usage: $0 NAME CONFIG JOURNAL_DIR REFERENCE_DIR OUT" >&2
  exit 2
fi
name=$1 config=$2 journal=$3 reference=$4 out=$5
moura=${MOURA:-moura}
for path in "$config" "$journal" "$reference"; do
  [ -e "$path" ] || { echo "$0: station $name: $path: no such file or folder" >&2; exit 2; }
done

months=$(find "$journal" -maxdepth 1 -name "$name-[0-9][0-9][0-9][0-9]-[0-9][0-9]-[0-9][0-9].csv" -printf '%f\n' |
         sed -E "s/^.*-([0-9]{4}-[0-9]{2})-[0-9]{2}\.csv$/\1/" | sort -u)
if [ -z "$months" ]; then
  echo "$0: station $name: no journal files $journal/$name-YYYY-MM-DD.csv" >&2
  exit 2
fi

dir=$out/$name
mkdir -p "$dir/reports"
# shellcheck disable=SC2086 # MOURA_REPROCESS_ARGS is a list of words
for month in $months; do
  start=$(date +%s.%N)
  rc=0
  "$moura" reprocess --config "$config" --journal "$journal" --reference "$reference" --db "$dir/store.sqlite" \
    --month "$month" --report-dir "$dir/reports" ${MOURA_REPROCESS_ARGS:-} >>"$dir/reprocess.log" 2>&1 || rc=$?
  end=$(date +%s.%N)
  printf '%s\t%s\t%s\t%s\t%d\n' "$name" "$month" "$start" "$end" "$rc" >>"$dir/months.tsv"
  if [ "$rc" -ne 0 ]; then
    echo "$0: station $name: month $month failed (exit $rc); see $dir/reprocess.log" >&2
    exit "$rc"
  fi
done
echo "station $name: $(echo "$months" | wc -l) months into $dir/store.sqlite"
