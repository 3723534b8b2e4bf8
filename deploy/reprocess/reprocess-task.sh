#!/usr/bin/env bash
# The station on line INDEX (0-based, comments and blank lines not counted) of a stations list, reprocessed
# by reprocess-station.sh. The one task of both schedulers: a Slurm array task (INDEX = SLURM_ARRAY_TASK_ID)
# and a GNU parallel job (INDEX = its argument).
#
#   reprocess-task.sh STATIONS_LIST INDEX OUT
#
# A stations list has one station a line: NAME CONFIG JOURNAL_DIR REFERENCE_DIR (whitespace between, no
# spaces inside; a relative path is taken from the list's folder); '#' starts a comment.
set -euo pipefail

if [ $# -ne 3 ]; then
  echo "usage: $0 STATIONS_LIST INDEX OUT" >&2
  exit 2
fi
list=$1 index=$2 out=$3
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
[ -f "$list" ] || { echo "$0: $list: no such file" >&2; exit 2; }
base=$(cd "$(dirname "$list")" && pwd)

line=$(sed -e 's/#.*//' -e '/^[[:space:]]*$/d' "$list" | sed -n "$((index + 1))p")
if [ -z "$line" ]; then
  echo "$0: $list: no station at index $index" >&2
  exit 2
fi
read -r name config journal reference extra <<<"$line"
if [ -z "${reference:-}" ] || [ -n "${extra:-}" ]; then
  echo "$0: $list: station at index $index: expected NAME CONFIG JOURNAL_DIR REFERENCE_DIR, got: $line" >&2
  exit 2
fi
abs() { case $1 in /*) echo "$1" ;; *) echo "$base/$1" ;; esac; }
exec "$here/reprocess-station.sh" "$name" "$(abs "$config")" "$(abs "$journal")" "$(abs "$reference")" "$out"
