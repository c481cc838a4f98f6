#!/usr/bin/env bash
# `boxpush predict` (by default `--paper-scale`: 100 seeds) on a Slurm cluster.
# Phase 1, training the large team on every seed, is a job array: each task
# trains its share of the seeds with the `boxpush train` arguments predict
# itself passes, into predict's OUT/train on a shared filesystem. One dependent
# job then runs `boxpush predict --resume`, which finds every seed trained
# (its checkpoint is complete, so predict's train only re-scores it: about 1 s
# a seed for the strong team of 10, the same greedy_score.json) and runs
# phases 2-4: keep, the node-set runs, the analysis and the report.
#
#   sbatch --array=0-19 launch_scripts/slurm_predict.sh            # 100 seeds, 5 per task
#   # then (or right away, with the array's job id):
#   PREDICT_FINISH=1 sbatch --dependency=afterok:<array job id> launch_scripts/slurm_predict.sh
#
# Settings (environment variables, all optional; give the finishing job the same):
#   BOXPUSH         the boxpush executable                 [target/release/boxpush]
#   PREDICT_CONFIG  task config                            [config/strong.yaml]
#   PREDICT_SEEDS   K: seeds 0..K-1 (predict --seeds 0..K-1) [unset: --paper-scale, 100]
#   PREDICT_OUT     predict's output folder (--out)        [runs/predict/<stem>_paper_scale,
#                                                           or runs/predict/<stem> with PREDICT_SEEDS]
#   PREDICT_JOBS    seeds trained at once per task         [the task's CPUs]
#   PREDICT_ARGS    more arguments for the finishing predict, e.g. "--domain-id 17"
#                   (pick a ROS domain no other job on that node uses)
#   PREDICT_FINISH=1  run predict's phases 2-4 instead of training
#
# Task i of n trains the seeds s with s mod n = i (`boxpush train --seeds
# i,i+n,...`). Tasks always pass --resume, so a task that is killed, pre-empted
# or requeued (`scontrol requeue`) continues each seed from its checkpoint; a
# folder from another config or trainer is refused, never overwritten. To start
# again from nothing, delete OUT/train first. A seed's results do not depend on
# --jobs or on which task trained it.
#
#SBATCH --job-name=boxpush-predict
#SBATCH --cpus-per-task=2
#SBATCH --mem=2G
#SBATCH --time=02:00:00
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --output=slurm-%x-%A_%a.out
set -euo pipefail

BOXPUSH="${BOXPUSH:-target/release/boxpush}"
CONFIG="${PREDICT_CONFIG:-config/strong.yaml}"
STEM="$(basename "${CONFIG%.*}")"
if [ -n "${PREDICT_SEEDS:-}" ]; then
  case "$PREDICT_SEEDS" in
    '' | *[!0-9]* | 0)
      echo "slurm_predict.sh: PREDICT_SEEDS must be a count of seeds, at least 1 (K: seeds 0..K-1)" >&2
      exit 2
      ;;
  esac
  SEEDS="$PREDICT_SEEDS"
  SCALE=(--seeds "0..$((SEEDS - 1))")
  OUT="${PREDICT_OUT:-runs/predict/$STEM}"
else
  SEEDS=100 # predict's PAPER_SEEDS
  SCALE=(--paper-scale)
  OUT="${PREDICT_OUT:-runs/predict/${STEM}_paper_scale}"
fi

if [ "${PREDICT_FINISH:-0}" = 1 ]; then
  # shellcheck disable=SC2086 # PREDICT_ARGS is a list of arguments
  exec "$BOXPUSH" predict --config "$CONFIG" "${SCALE[@]}" --resume --out "$OUT" \
    ${PREDICT_ARGS:-}
fi

INDEX="${SLURM_ARRAY_TASK_ID:-0}"
COUNT="${SLURM_ARRAY_TASK_COUNT:-1}"
if [ -n "${SLURM_ARRAY_TASK_MIN:-}" ] && [ "$SLURM_ARRAY_TASK_MIN" != 0 ]; then
  echo "slurm_predict.sh: use --array=0-<n-1> (tasks are numbered from 0)" >&2
  exit 2
fi
MINE=()
for ((seed = INDEX; seed < SEEDS; seed += COUNT)); do
  MINE+=("$seed")
done
if [ "${#MINE[@]}" = 0 ]; then
  echo "slurm_predict.sh: task $INDEX of $COUNT has no seed ($SEEDS seeds in all)"
  exit 0
fi
LIST="$(
  IFS=,
  echo "${MINE[*]}"
)"
JOBS="${PREDICT_JOBS:-${SLURM_CPUS_PER_TASK:-1}}"
echo "slurm_predict.sh: task $INDEX of $COUNT trains seeds $LIST into $OUT/train"

# predict's phase 1 is `train --config CONFIG --seeds 0..K-1 --out-dir OUT/train
# --overwrite|--resume` (predict/src/plan.rs): the same config file (its stem
# names the seed folders, its text is checked on resume), the same default
# evaluation (--eval-runs 100, --eval-seed 0). --jobs changes no result.
exec "$BOXPUSH" train --config "$CONFIG" --seeds "$LIST" --out-dir "$OUT/train" \
  --resume --jobs "$JOBS"
