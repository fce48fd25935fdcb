#!/usr/bin/env bash
# Renders a snowfall shot as a Slurm job array: task I of N renders the frames at
# positions I, I+N, I+2N, ... of the shot (`--shard auto` reads SLURM_ARRAY_TASK_*),
# with --resume, so that a task that is requeued (node failure, preemption,
# `scontrol requeue`) keeps the frames it finished and renders the rest.
#
#   mkdir -p logs
#   sbatch --array=0-7 farm/slurm/render.sbatch configs/quickstart.toml /shared/out/quickstart
#   snowfall status /shared/out/quickstart      # exit 0 once every frame is in place
#
# CONFIG and OUT must be on a filesystem every node sees (NFS or similar). Extra
# arguments go to `snowfall render` (`--set output.width=1920`, `--order binary`).
# SNOWFALL names the binary (default: `snowfall` on PATH). SNOWFALL_MODE=claim shares
# the frames by claims instead of shards (`--claim`: workers that finish early take
# the next unclaimed frame; use it when frames cost very different times).
#SBATCH --job-name=snowfall
#SBATCH --array=0-3
#SBATCH --cpus-per-task=1
#SBATCH --output=logs/snowfall-%A_%a.log
#SBATCH --open-mode=append
#SBATCH --requeue
set -euo pipefail
CONFIG=${1:?usage: sbatch [--array=0-N] farm/slurm/render.sbatch CONFIG OUT_DIR [render flags]}
OUT=${2:?usage: sbatch [--array=0-N] farm/slurm/render.sbatch CONFIG OUT_DIR [render flags]}
shift 2
SNOWFALL=${SNOWFALL:-snowfall}
THREADS=${SLURM_CPUS_PER_TASK:-1}
echo "snowfall task ${SLURM_ARRAY_TASK_ID:-?} of job ${SLURM_ARRAY_JOB_ID:-?} on $(hostname), attempt $((${SLURM_RESTART_COUNT:-0} + 1)), $THREADS thread(s)"
if [ "${SNOWFALL_MODE:-shard}" = claim ]; then
  exec "$SNOWFALL" render "$CONFIG" --out "$OUT" --claim --threads "$THREADS" "$@"
fi
exec "$SNOWFALL" render "$CONFIG" --out "$OUT" --shard auto --resume --threads "$THREADS" "$@"
