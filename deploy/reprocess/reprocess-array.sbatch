#!/usr/bin/env bash
# A Slurm job array of a network's reprocessing: one array task per station of STATIONS_LIST, each
# station's months in order within its task. Submit with submit-slurm.sh (it counts the stations and
# sets --array and MOURA_REPROCESS_DIR), or by hand:
#
#   sbatch --array=0-$((N - 1)) --export=ALL,MOURA_REPROCESS_DIR=$PWD/deploy/reprocess \
#     deploy/reprocess/reprocess-array.sbatch STATIONS_LIST OUT
#
# One CPU a task: `moura reprocess` is one stream of frames through the service's pipeline.
#SBATCH --job-name=moura-reprocess
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --output=moura-reprocess-%A_%a.out
set -euo pipefail

if [ $# -ne 2 ] || [ -z "${SLURM_ARRAY_TASK_ID:-}" ]; then
  echo "usage: sbatch --array=0-N reprocess-array.sbatch STATIONS_LIST OUT (an array task of Slurm)" >&2
  exit 2
fi
# Slurm runs a copy of this script from its spool: the other scripts are found through the submitter's
# MOURA_REPROCESS_DIR.
dir=${MOURA_REPROCESS_DIR:?set MOURA_REPROCESS_DIR to deploy/reprocess (submit-slurm.sh does)}
exec "$dir/reprocess-task.sh" "$1" "$SLURM_ARRAY_TASK_ID" "$2"
