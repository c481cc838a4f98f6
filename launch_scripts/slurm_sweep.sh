#!/usr/bin/env bash
# A brute-force sweep (`boxpush sweep`) as a Slurm job array: one array task
# per shard, every task writing its cells into the same output folder on a
# shared filesystem, then one dependent job that merges them.
#
#   sbatch --array=0-19 launch_scripts/slurm_sweep.sh            # 20 shards
#   # when the array is done (or: sbatch --dependency=afterok:<array job id> ...):
#   SWEEP_MERGE=1 sbatch launch_scripts/slurm_sweep.sh
#
# Settings (environment variables, all optional):
#   BOXPUSH        the boxpush executable   [target/release/boxpush]
#   SWEEP_CONFIG   task config              [config/strong.yaml]
#   SWEEP_TEAMS    team sizes               [1..20]
#   SWEEP_SEEDS    seeds, as --seeds     [0..9]
#   SWEEP_OUT      shared output folder     [runs/sweep/<config stem>]
#   SWEEP_JOBS     cells at once per task   [the task's CPUs]
#   SWEEP_REPORT   a predict report folder  [runs/predict/<config stem>/report if present]
#   SWEEP_MERGE=1  merge instead of training
#
# Shard i of n takes the cells whose index in the team-major grid is i mod n, so
# every task gets a mix of small and large teams. A task that is killed or
# pre-empted can simply be run again (`scontrol requeue`, or the same sbatch):
# finished cells are kept, a half-trained cell continues from its checkpoint.
# (--requeue lets `scontrol requeue` and pre-emption requeue a task even where
# the cluster's JobRequeue is 0; --open-mode=append keeps every try's output.)
# A task ended by `scancel` fails the merge's afterok dependency for good, even
# once requeued: `scontrol update JobId=<merge> Dependency=afterok:<A>_0:<A>_1:...`
# (docs/cluster.md).
# Every task writes only its own cells (atomically), so tasks never clash;
# shards may also write to separate folders and be merged with
# `boxpush sweep merge DIR1 DIR2 ... --out-dir DIR`.
#
#SBATCH --job-name=boxpush-sweep
#SBATCH --cpus-per-task=2
#SBATCH --mem=2G
#SBATCH --time=02:00:00
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --output=slurm-%x-%A_%a.out
set -euo pipefail

BOXPUSH="${BOXPUSH:-target/release/boxpush}"
CONFIG="${SWEEP_CONFIG:-config/strong.yaml}"
TEAMS="${SWEEP_TEAMS:-1..20}"
SEEDS="${SWEEP_SEEDS:-0..9}"
STEM="$(basename "${CONFIG%.*}")"
OUT="${SWEEP_OUT:-runs/sweep/$STEM}"
REPORT=()
if [ -n "${SWEEP_REPORT:-}" ]; then
  REPORT=(--predict-report "$SWEEP_REPORT")
fi

if [ "${SWEEP_MERGE:-0}" = 1 ]; then
  # All tasks wrote into one folder: merging it into itself checks that every
  # cell is there and writes the CSVs, the figure and the verdict.
  exec "$BOXPUSH" sweep merge "$OUT" --out-dir "$OUT" "${REPORT[@]}"
fi

INDEX="${SLURM_ARRAY_TASK_ID:-0}"
COUNT="${SLURM_ARRAY_TASK_COUNT:-1}"
# SLURM_ARRAY_TASK_COUNT counts tasks; the ids must be 0..COUNT-1 (--array=0-N).
if [ -n "${SLURM_ARRAY_TASK_MIN:-}" ] && [ "$SLURM_ARRAY_TASK_MIN" != 0 ]; then
  echo "slurm_sweep.sh: use --array=0-<n-1> (shards are numbered from 0)" >&2
  exit 2
fi
JOBS="${SWEEP_JOBS:-${SLURM_CPUS_PER_TASK:-1}}"

exec "$BOXPUSH" sweep --config "$CONFIG" --teams "$TEAMS" --seeds "$SEEDS" \
  --shard "$INDEX/$COUNT" --jobs "$JOBS" --out-dir "$OUT" "${REPORT[@]}"
