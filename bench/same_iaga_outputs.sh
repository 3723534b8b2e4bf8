#!/usr/bin/env bash
# Do two moura binaries give the same `moura iaga info` and `moura iaga dump` outputs (stdout, stderr, exit
# status)? For a change that makes them faster and must not change them (issue 17).
#   bench/same_iaga_outputs.sh OLD_MOURA NEW_MOURA [WORK_DIR] [DAY_FILES_DIR]
# Over the real files of ../shared/data (the IAGA-2002 minutes and seconds, the hourly ESK years, the Kyoto
# ASY/SYM years decompressed), damaged copies of them (a bad date, time, day of year, value, a value too
# many, a repeated and a backward time, a header line that is none, a truncated last line, CRLF line ends,
# an empty file, a header alone, Latin-1 in a header, two files of different elements), with and without
# --skip-bad, and over DAY_FILES_DIR when given (`build/bench/bench_iaga_read --keep FILE` leaves the
# bench's 365 day files beside FILE). Prints a line per case, `same` or `DIFF`; exits 1 when any differs.
set -uo pipefail
old=$(realpath "$1") new=$(realpath "$2")
repo="$(cd "$(dirname "$0")/.." && pwd)"
data="$repo/../shared/data"
work=${3:-$(mktemp -d)}
days=${4:+$(realpath "$4")}
mkdir -p "$work/in" && cd "$work"
real=("$data"/iaga2002/*.min "$data"/iaga2002/*.sec "$data"/activity/*.hor)
for f in "$data"/activity/SYM-201[23].dat.txt.bz2; do
  [ -f "in/$(basename "$f" .bz2)" ] || bzcat "$f" > "in/$(basename "$f" .bz2)"
  real+=("in/$(basename "$f" .bz2)")
done
esk=("$data"/iaga2002/esk2003*.min)
src=${esk[0]}
# damage NAME SED-SCRIPT: a copy of the first ESK day with one change.
damage() { sed "$2" "$src" > "in/$1.min"; }
damage bad_date '30s/^2003-10-29/2003-13-29/'
damage bad_time '40s/ \([0-9][0-9]\):[0-9][0-9]:00/ \1:63:00/'
damage bad_doy '50s/ 302 / 303 /'
damage bad_value '60s/\(.\{35\}\)[0-9]/\1x/'
damage extra_value '70s/$/   1.00/'
damage repeated_time '80s/.*/&\n&/'
damage backward_time '90{h;d};91G'
damage header_garbage '3s/.*/this is not a header line/'
damage among_data '100s/^/ # a comment\n/'
damage crlf 's/$/\r/'
damage short_line '200s/.\{20\}$//'
head -c -30 "$src" > in/truncated.min
: > in/empty.min
sed '/^DATE/q' "$src" > in/header_only.min
sed 's/Eskdalemuir/Esk\xe9dalemuir/' "$src" > in/latin1.min
damaged=(in/*.min)
hdz=("$data"/iaga2002/bou20141101vmin.min)
run() {  # run BINARY PREFIX
  local m=$1 p=$2 i=0
  case_() {  # case_ NAME ARGS...: stdout, stderr and status of one command
    local name=$1
    shift
    "$m" "$@" > "$p.$name.out" 2> "$p.$name.err"
    echo "exit $?" >> "$p.$name.err"
  }
  case_ info_real iaga info "${real[@]}"
  case_ info_damaged iaga info "${damaged[@]}" "${real[@]}"
  case_ info_damaged_skip iaga info --skip-bad "${damaged[@]}"
  for f in "${damaged[@]}"; do
    n=$(basename "$f" .min)
    case_ "info_$n" iaga info "$f"
    case_ "dump_$n" iaga dump "$f"
    case_ "dump_skip_$n" iaga dump --skip-bad "$f" --format json
  done
  case_ dump_esk iaga dump "${esk[@]}"
  case_ dump_esk_xyz_json iaga dump "${esk[@]}" --frame xyz --format json
  case_ dump_esk_overlap iaga dump "${esk[@]}" "$src" in/crlf.min
  case_ dump_mixed iaga dump "${esk[@]}" "${hdz[@]}"
  case_ dump_bou_xyz iaga dump "${hdz[@]}" --frame xyz
  case_ dump_bou iaga dump "${hdz[@]}" --format json
  case_ dump_llo_sec iaga dump "$data"/iaga2002/LLO20200106vsec.sec
  case_ dump_llo_min_xyz iaga dump "$data"/iaga2002/LLO20200106vmin.min --frame xyz
  case_ dump_hor iaga dump "$data"/activity/esk201[23]dhor.hor --frame xyz
  case_ dump_sym iaga dump in/SYM-2012.dat.txt in/SYM-2013.dat.txt
  case_ dump_sym_json iaga dump in/SYM-2013.dat.txt --format json
  if [ -n "$days" ]; then
    case_ info_days iaga info "$days"/*
    case_ dump_days iaga dump "$days"/*
    case_ dump_days_xyz iaga dump "$days"/* --frame xyz --format json
  fi
}
run "$old" old
run "$new" new
status=0
for f in old.*; do
  n="new.${f#old.}"
  if cmp -s "$f" "$n"; then echo "same ${f#old.}"; else echo "DIFF ${f#old.}"; status=1; fi
done
echo "(outputs in $work)"
exit $status
