#!/usr/bin/env bash
# Adaptive search with Optuna's command-line ask/tell loop: Optuna proposes (actor lr, critic
# lr, γ), psac trains that config, `psac sweep score` reports its final AverageEpRet, and Optuna
# is told the value. The study lives in SQLite, so the loop can be stopped and restarted, and
# several copies of this script (on several machines sharing the storage) can run at once.
#   pip install optuna
#   cluster/optuna/ask_tell.sh [TRIALS] [BASE_CONFIG] [OUT_ROOT]
set -euo pipefail
trials=${1:-20}
base=${2:-configs/open.toml}
root=${3:-runs/optuna}
PSAC="${PSAC:-psac}"
OPTUNA="${OPTUNA:-optuna}"
study=${STUDY:-psac-open}
mkdir -p "$root"
storage=${STORAGE:-sqlite:///$root/optuna.db}
"$OPTUNA" create-study --storage "$storage" --study-name "$study" --direction maximize --skip-if-exists
space='{
  "sac.actor_lr":  {"name": "FloatDistribution", "attributes": {"low": 1e-4, "high": 3e-3, "log": true, "step": null}},
  "sac.critic_lr": {"name": "FloatDistribution", "attributes": {"low": 1e-4, "high": 3e-3, "log": true, "step": null}},
  "sac.gamma":     {"name": "FloatDistribution", "attributes": {"low": 0.95, "high": 0.995, "log": false, "step": null}}
}'
for ((t = 0; t < trials; t++)); do
  # `optuna ask` prints {"number": N, "params": {...}} on stdout.
  ask=$("$OPTUNA" ask --storage "$storage" --study-name "$study" --sampler TPESampler --search-space "$space")
  number=$(python3 -c 'import json, sys; print(json.loads(sys.argv[1])["number"])' "$ask")
  sets=$(python3 -c 'import json, sys; print(" ".join(f"--set {k}={v!r}" for k, v in json.loads(sys.argv[1])["params"].items()))' "$ask")
  dir="$root/trial-$number"
  # shellcheck disable=SC2086 # $sets is a list of --set arguments
  if "$PSAC" train --config "$base" --out "$dir" --device "${PSAC_DEVICE:-auto}" $sets &&
    value=$("$PSAC" sweep score "$dir" --metric final_avg_ep_ret); then
    "$OPTUNA" tell --storage "$storage" --study-name "$study" --trial-number "$number" --values "$value" --state complete
  else
    "$OPTUNA" tell --storage "$storage" --study-name "$study" --trial-number "$number" --state fail
  fi
done
"$OPTUNA" best-trial --storage "$storage" --study-name "$study"
