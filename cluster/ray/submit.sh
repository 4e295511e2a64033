#!/usr/bin/env bash
# One Ray job per psac sweep trial, through the Ray Jobs CLI:
#   ray job submit -- psac sweep run --out DIR --trial I
#   cluster/ray/submit.sh SWEEP.toml SWEEP_DIR            # plan, submit all, wait, collect
# RAY_ADDRESS names the cluster (e.g. http://head:8265); SWEEP_DIR must be on storage the
# workers share. Each job asks Ray for RAY_TRIAL_CPUS CPUs (and RAY_TRIAL_GPUS GPUs), so Ray
# places and queues them; a failed or stopped job resumes its trial when submitted again.
set -euo pipefail
[ $# -eq 2 ] || { echo "usage: $0 SWEEP.toml SWEEP_DIR" >&2; exit 2; }
file=$1 dir=$2
PSAC="${PSAC:-psac}"
RAY="${RAY:-ray}"
"$PSAC" sweep plan --config "$file" --out "$dir"
n=$(python3 -c 'import json, sys; print(len(json.load(open(sys.argv[1]))["trials"]))' "$dir/manifest.json")
pids=()
for ((i = 0; i < n; i++)); do
  # Without --no-wait, `ray job submit` follows the job's logs and returns its exit status.
  "$RAY" job submit --submission-id "psac-$(basename "$dir")-$i-$(date +%s)" \
    --entrypoint-num-cpus "${RAY_TRIAL_CPUS:-4}" --entrypoint-num-gpus "${RAY_TRIAL_GPUS:-0}" \
    -- "$PSAC" sweep run --out "$dir" --trial "$i" --device auto > "$dir/ray-trial-$i.log" 2>&1 &
  pids+=($!)
done
failed=0
for i in "${!pids[@]}"; do
  wait "${pids[$i]}" || { echo "trial $i failed: see $dir/ray-trial-$i.log" >&2; failed=1; }
done
"$PSAC" sweep collect --out "$dir"
exit $failed
