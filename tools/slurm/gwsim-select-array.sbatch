#!/bin/bash
# One shard of a `gwsim select` sweep per Slurm array task.
#
#   sbatch --array=0-$((N-1)) tools/slurm/gwsim-select-array.sbatch SWEEP.json OUT_DIR [gwsim select options]
#
# Task K of N writes OUT_DIR/shard-K (results.json, renders, scripts); `gwsim select merge`
# combines them (tools/slurm/submit-select-sweep submits both, the merge after the array).
# GWSIM names the gwsim binary (default: gwsim on PATH). Each task uses the CPUs Slurm gives it.
#SBATCH --job-name=gwsim-select
#SBATCH --cpus-per-task=1
#SBATCH --output=gwsim-select-%A_%a.log
set -euo pipefail
if [ $# -lt 2 ]; then
  echo "usage: sbatch --array=0-(N-1) $0 SWEEP.json OUT_DIR [gwsim select options]" >&2
  exit 2
fi
sweep=$1
out=$2
shift 2
: "${SLURM_ARRAY_TASK_ID:?run this as a Slurm array job (sbatch --array=...)}"
: "${SLURM_ARRAY_TASK_COUNT:?run this as a Slurm array job (sbatch --array=...)}"
gwsim=${GWSIM:-gwsim}
# Tasks are numbered from the array's first index; shards from 0.
k=$((SLURM_ARRAY_TASK_ID - ${SLURM_ARRAY_TASK_MIN:-0}))
exec "$gwsim" -q select --sweep "$sweep" --shard "$k/$SLURM_ARRAY_TASK_COUNT" \
  --threads "${SLURM_CPUS_PER_TASK:-1}" --out "$out/shard-$k" "$@"
