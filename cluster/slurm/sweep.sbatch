#!/usr/bin/env bash
# One psac sweep trial per Slurm array task. Submit with cluster/slurm/submit.sh, or by hand:
#   psac sweep plan --config configs/sweeps/lr.toml --out /shared/sweeps/lr
#   sbatch --array=0-15 --export=ALL,SWEEP_DIR=/shared/sweeps/lr cluster/slurm/sweep.sbatch
#   psac sweep collect --out /shared/sweeps/lr        # when the array has finished
# SWEEP_DIR must be on a filesystem every node sees. A task that is preempted, requeued or
# resubmitted resumes its trial from the last checkpoint; a finished trial is not redone.
#SBATCH --job-name=psac-sweep
#SBATCH --cpus-per-task=4
#SBATCH --mem=8G
#SBATCH --time=04:00:00
#SBATCH --requeue
# SIGTERM to psac 120 s before the time limit: it finishes its epoch, checkpoints, exits 130.
#SBATCH --signal=B:TERM@120
#SBATCH --output=psac-sweep-%A_%a.out
# For a GPU per trial, add:  #SBATCH --gres=gpu:1   (psac picks the GPU with --device auto)
set -euo pipefail
: "${SWEEP_DIR:?set SWEEP_DIR to the directory psac sweep plan wrote}"
: "${SLURM_ARRAY_TASK_ID:?submit as an array job: sbatch --array=0-(N-1)}"
PSAC="${PSAC:-psac}"
# exec: psac becomes the batch shell, so Slurm's --signal reaches it.
exec "$PSAC" sweep run --out "$SWEEP_DIR" --trial "$SLURM_ARRAY_TASK_ID" --device "${PSAC_DEVICE:-auto}"
