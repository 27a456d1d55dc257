#!/bin/bash
# regrow workers as a SLURM job array: one `regrow worker --burst` per array task.
#
#   export REGROW_SERVER=http://regrow-host:8000 REGROW_TOKEN=...   # sbatch passes them on
#   sbatch --array=0-31 deploy/slurm/regrow-worker.sbatch
#
# Each task pulls runs from the server's queue until it is empty, then ends (exit 0). Near
# the time limit SLURM sends SIGTERM (--signal below): the worker finishes its iteration,
# checkpoints, gives its run back and exits 75 ("retry", worker/exit_codes.py); another
# task, or a later array, resumes the run from that checkpoint. So --time bounds a task,
# not a run. `scancel --signal=TERM --batch JOB_TASK` stops one task the same way.
# docs/scaling.md says what must reach what.
#
#SBATCH --job-name=regrow-worker
#SBATCH --array=0-3
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --time=08:00:00
#SBATCH --signal=B:TERM@300
#SBATCH --output=regrow-worker-%A_%a.out
# --signal: 300 s ahead of the limit, time for an iteration (Maze-v1: about 2 s; a
# SparseReacher iteration is shorter) and a checkpoint upload, with a wide margin.
# B: sends it to the batch shell, which `exec` below makes the worker itself, so it
# arrives once.
set -euo pipefail
: "${REGROW_SERVER:?set REGROW_SERVER to the URL of the regrow server}"
# The command: `regrow` on PATH, or e.g. REGROW=/shared/venv/bin/regrow.
read -r -a regrow <<< "${REGROW:-regrow}"
task="${SLURM_ARRAY_JOB_ID:-$SLURM_JOB_ID}_${SLURM_ARRAY_TASK_ID:-0}"
# MCAP parts are written locally before upload: node-local scratch, not a shared home.
log_dir="${SLURM_TMPDIR:-${TMPDIR:-/tmp}}/regrow-worker-$task"
exec "${regrow[@]}" worker --burst --name "slurm-$task" --log-dir "$log_dir" "$@"
