#!/usr/bin/env bash
# Plan a sweep, submit one array task per trial, and a collect job that runs after them all.
#   cluster/slurm/submit.sh SWEEP.toml SWEEP_DIR [extra sbatch arguments ...]
# e.g. cluster/slurm/submit.sh configs/sweeps/lr.toml /shared/sweeps/lr --partition=gpu --gres=gpu:1
set -euo pipefail
[ $# -ge 2 ] || { echo "usage: $0 SWEEP.toml SWEEP_DIR [sbatch args...]" >&2; exit 2; }
file=$1 dir=$2
shift 2
PSAC="${PSAC:-psac}"
"$PSAC" sweep plan --config "$file" --out "$dir"
n=$(python3 -c 'import json, sys; print(len(json.load(open(sys.argv[1]))["trials"]))' "$dir/manifest.json")
here=$(cd "$(dirname "$0")" && pwd)
array=$(sbatch --parsable --array=0-$((n - 1)) --export=ALL,SWEEP_DIR="$dir",PSAC="$PSAC" "$@" "$here/sweep.sbatch")
echo "submitted array job $array ($n trials)"
sbatch --parsable --dependency=afterany:"$array" --job-name=psac-collect \
  --wrap "$PSAC sweep collect --out '$dir'"
