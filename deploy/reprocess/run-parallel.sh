#!/usr/bin/env bash
# A network's reprocessing on one host under GNU parallel: the same task as a Slurm array task
# (reprocess-task.sh), one station a job, each station's months in order within its job.
#
#   run-parallel.sh [-j JOBS] STATIONS_LIST OUT
#
# JOBS: stations at once (default: the host's cores). Exit 0 when every station succeeded; else the
# number of stations that failed (GNU parallel's count), and OUT/parallel.joblog names them.
set -euo pipefail

here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
jobs=$(nproc)
if [ "${1:-}" = "-j" ]; then
  jobs=$2
  shift 2
fi
if [ $# -ne 2 ]; then
  echo "usage: $0 [-j JOBS] STATIONS_LIST OUT" >&2
  exit 2
fi
list=$1 out=$2
[ -f "$list" ] || { echo "$0: $list: no such file" >&2; exit 2; }
n=$(sed -e 's/#.*//' -e '/^[[:space:]]*$/d' "$list" | wc -l)
[ "$n" -gt 0 ] || { echo "$0: $list: no stations" >&2; exit 2; }
mkdir -p "$out"
seq 0 $((n - 1)) | parallel --will-cite -j "$jobs" --joblog "$out/parallel.joblog" \
  "$here/reprocess-task.sh" "$list" {} "$out"
