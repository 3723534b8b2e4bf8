#!/usr/bin/env bash
# Submits a network's reprocessing to Slurm: one array task per station of STATIONS_LIST (reprocess-array.sbatch).
#
#   submit-slurm.sh [--wait] [--max-running K] STATIONS_LIST OUT [sbatch options ...]
#
# --wait: return when every task has ended (exit 0 only when all succeeded). --max-running K: at most K
# stations at once (--array=…%K). Further options go to sbatch (--partition, --time, --mem …).
set -euo pipefail

here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
wait=() throttle=""
while [ $# -gt 0 ]; do
  case $1 in
    --wait) wait=(--wait); shift ;;
    --max-running) throttle="%$2"; shift 2 ;;
    *) break ;;
  esac
done
if [ $# -lt 2 ]; then
  echo "usage: $0 [--wait] [--max-running K] STATIONS_LIST OUT [sbatch options ...]" >&2
  exit 2
fi
list=$1 out=$2
shift 2
[ -f "$list" ] || { echo "$0: $list: no such file" >&2; exit 2; }
n=$(sed -e 's/#.*//' -e '/^[[:space:]]*$/d' "$list" | wc -l)
[ "$n" -gt 0 ] || { echo "$0: $list: no stations" >&2; exit 2; }
list=$(cd "$(dirname "$list")" && pwd)/$(basename "$list")
mkdir -p "$out"
out=$(cd "$out" && pwd)
exec sbatch "${wait[@]}" --parsable --array="0-$((n - 1))$throttle" --chdir="$out" \
  --export="ALL,MOURA_REPROCESS_DIR=$here" "$@" "$here/reprocess-array.sbatch" "$list" "$out"
