#!/usr/bin/env bash
# Plan a sweep, submit one array task per trial, and a collect job that runs after them all.
#   cluster/slurm/submit.sh SWEEP.toml SWEEP_DIR [extra sbatch arguments ...]
# e.g. cluster/slurm/submit.sh configs/sweeps/lr.toml /shared/sweeps/lr --partition=gpu --account=proj
# The extra arguments (partition, account, QOS, ...) go to both the array job and the collect
# job; a --gres or --cpus-per-task among them is asked for by the collect job too.
set -euo pipefail
[ $# -ge 2 ] || { echo "usage: $0 SWEEP.toml SWEEP_DIR [sbatch args...]" >&2; exit 2; }
file=$1 dir=$2
shift 2
PSAC="${PSAC:-psac}"
"$PSAC" sweep plan --config "$file" --out "$dir"
dir=$(cd "$dir" && pwd)
n=$(python3 -c 'import json, sys; print(len(json.load(open(sys.argv[1]))["trials"]))' "$dir/manifest.json")
here=$(cd "$(dirname "$0")" && pwd)
# --parsable prints "jobid" or "jobid;cluster": the dependency takes the id alone.
array=$(sbatch --parsable --array=0-$((n - 1)) --export=ALL,SWEEP_DIR="$dir",PSAC="$PSAC" "$@" "$here/sweep.sbatch")
array_id=${array%%;*}
echo "submitted array job $array_id ($n trials)"
collect=$(sbatch --parsable --dependency=afterany:"$array_id" --job-name=psac-collect "$@" \
  --wrap "$(printf '%q ' "$PSAC" sweep collect --out "$dir")")
echo "submitted collect job ${collect%%;*} (after array job $array_id)"
