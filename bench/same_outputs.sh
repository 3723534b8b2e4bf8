#!/usr/bin/env bash
# Do two moura binaries give the same outputs? For a refactor that must not change behaviour
# (issue 12): the same campaigns and files through both, then `cmp` of every output.
#   bench/same_outputs.sh OLD_MOURA NEW_MOURA [WORK_DIR]
# The campaigns are simulated once, with the OLD binary (3 days of the Halloween storm at ESK and a
# quiet day at BOU, from ../shared/data, the truth's Z2 ΔOFFSET −0.0339 against the shipped −0.0379).
# Prints a line per output, `same` or `DIFF`, and exits 1 when any differs.
set -euo pipefail
old=$1 new=$2
repo="$(cd "$(dirname "$0")/.." && pwd)"
shared="$repo/../shared/data/iaga2002"
work=${3:-$(mktemp -d)}
mkdir -p "$work" && cd "$work"
cfg="$repo/config/moura-qm.toml"
esk=("$shared"/esk2003102[9]dmin.min "$shared"/esk2003103[01]dmin.min)
bou="$shared/bou20141101vmin.min"
if [ ! -f raw_esk.csv ]; then
  sed 's/offset_drift_per_c = -0.0379/offset_drift_per_c = -0.0339/' "$cfg" > truth.toml
  "$old" simulate --config truth.toml --reference "${esk[@]}" --out raw_esk.csv --seed 5
  "$old" simulate --config truth.toml --reference "$bou" --out raw_bou.csv --seed 7
fi
run() {  # run BINARY PREFIX: every output that must not change
  local m=$1 p=$2
  "$m" compare --config "$cfg" --raw raw_esk.csv --reference "${esk[@]}" --out "${p}_esk.json" 2> "${p}_esk.err" || true
  "$m" compare --config "$cfg" --raw raw_bou.csv --reference "$bou" --out "${p}_bou.json" 2> "${p}_bou.err" || true
  "$m" storms --reference "$shared"/esk2003*.min --json > "${p}_storms.json" 2>&1 || true
  "$m" calibrate --config "$cfg" --in raw_bou.csv --out "${p}_cal.csv" --stats > "${p}_calstats.txt" 2>&1 || true
  "$m" iaga dump "$shared"/esk2003*.min --frame xyz > "${p}_dump.csv" 2>&1 || true
  "$m" iaga info "$shared"/*.min "$shared"/*.sec > "${p}_info.json" 2>&1 || true
  "$m" config check "$cfg" > "${p}_config.toml" 2>&1 || true
  "$m" filter --in "$shared"/LLO20200106vsec.sec --out "${p}_filter.min" > /dev/null 2>&1 || true
  "$m" --help > "${p}_help.txt" 2>&1 || true
}
run "$old" old
run "$new" new
status=0
for f in old_*; do
  n="new_${f#old_}"
  if cmp -s "$f" "$n"; then echo "same ${f#old_}"; else echo "DIFF ${f#old_}"; status=1; fi
done
echo "(outputs in $work)"
exit $status
