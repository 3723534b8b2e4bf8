#!/usr/bin/env bash
# Submits a network's reprocessing to Slurm: one array task per station of STATIONS_LIST (reprocess-array.sbatch).
#
#   submit-slurm.sh [--wait [--timeout S]] [--max-running K] STATIONS_LIST OUT [sbatch options ...]
#
# Prints the job id. --wait: return when every task has ended, with 0 only when all succeeded (it asks
# squeue every second, then scontrol for the tasks' exit codes: sooner than sbatch --wait, whose polling
# backs off to many seconds, and needs no accounting database); --timeout S: cancel the job (scancel) and
# exit 1 when it has not ended after S seconds. --max-running K: at most K
# stations at once (--array=…%K). Further options go to sbatch (--partition, --time, --mem …).
set -euo pipefail

here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
wait=0 timeout=0 throttle=""
while [ $# -gt 0 ]; do
  case $1 in
    --wait) wait=1; shift ;;
    --timeout) timeout=$2; shift 2 ;;
    --max-running) throttle="%$2"; shift 2 ;;
    *) break ;;
  esac
done
if [ $# -lt 2 ]; then
  echo "usage: $0 [--wait [--timeout S]] [--max-running K] STATIONS_LIST OUT [sbatch options ...]" >&2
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
job=$(sbatch --parsable --array="0-$((n - 1))$throttle" --chdir="$out" \
  --export="ALL,MOURA_REPROCESS_DIR=$here" "$@" "$here/reprocess-array.sbatch" "$list" "$out")
job=${job%%;*}
echo "$job"
[ "$wait" -eq 1 ] || exit 0
while [ -n "$(squeue -h -j "$job" -o %i 2>/dev/null)" ]; do
  if [ "$timeout" -gt 0 ] && [ "$SECONDS" -ge "$timeout" ]; then
    scancel "$job" || true
    echo "$0: job $job: not ended after $timeout s: cancelled; $(squeue -h -j "$job" -o '%i %T %R' | tr '\n' ';')" >&2
    exit 1
  fi
  sleep 1
done
# Every task's ExitCode=status:signal, while Slurm still knows the job (MinJobAge, 300 s by default).
codes=$(scontrol -o show job "$job" 2>/dev/null | grep -o 'ExitCode=[0-9]*:[0-9]*' || true)
[ "$(echo "$codes" | grep -c .)" -eq "$n" ] ||
  { echo "$0: job $job: $n tasks, but Slurm gives $(echo "$codes" | grep -c .) exit codes" >&2; exit 1; }
bad=$(echo "$codes" | grep -vc 'ExitCode=0:0' || true)
[ "$bad" -eq 0 ] || { echo "$0: job $job: $bad of $n stations failed (see $out/moura-reprocess-${job}_*.out)" >&2; exit 1; }
