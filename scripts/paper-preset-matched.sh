#!/usr/bin/env bash
# The paper's own Algorithm 2 (configs/psac-paper.toml: 64 envs, one update per vector step,
# so 1,000 online updates in 64k env steps) given D-SAC's update count instead
# (train.updates_per_step = 16: 16,000 online updates against D-SAC's 15,488), seeds 0..N-1:
#   scripts/paper-preset-matched.sh [SEEDS] > docs/results/paper/paper-preset-matched.md
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/lib.sh
private_runtime_dir
seeds=${1:-5}
psac=$(psac_binary)
out=${PAPER_MATCHED_OUT:-runs/paper-preset-matched}
mkdir -p "$out"
echo "# The paper preset with D-SAC's update count"
echo
echo "Regenerate: \`scripts/paper-preset-matched.sh $seeds > docs/results/paper/paper-preset-matched.md\` (runs in \`$out/seed-S\`; an interrupted run resumes)."
echo
echo "\`psac train --config configs/psac-paper.toml --set train.updates_per_step=16 --set run.seed=S\`: the paper's Algorithm 2 exactly, with 16 gradient updates per vector step of 64 env steps instead of 1, so 16,000 online updates in 64,000 env steps (D-SAC: 15,488), plus its 1,000 pre-training updates. Final success is the last epoch's training success; eval is the deterministic policy from the exact start."
echo
echo "| seed | env steps to 90% training success | last-epoch training success | eval success / collision | updates |"
echo "|---|---|---|---|---|"
for s in $(seq 0 $((seeds - 1))); do
  d="$out/seed-$s"
  if [ -f "$d/checkpoint.bin" ]; then
    "$psac" train --resume "$d" > /dev/null 2>&1 || true
  fi
  if [ ! -f "$d/eval/eval.json" ]; then
    rm -rf "$d"
    "$psac" train --config configs/psac-paper.toml --set train.updates_per_step=16 --set run.seed="$s" --out "$d" > /dev/null 2>&1
  fi
  python3 - "$d" <<'PY'
import json, sys, os
d = sys.argv[1]
rows = [json.loads(l) for l in open(os.path.join(d, "metrics.jsonl")) if l.strip()]
to90 = next((r["env_steps"] for r in rows if (r.get("success_rate") or 0) >= 0.9), None)
last = rows[-1]
ev = json.load(open(os.path.join(d, "eval", "eval.json")))
s = os.path.basename(d).split("-")[1]
print(f"| {s} | {to90 if to90 is not None else 'never'} | {100*(last.get('success_rate') or 0):.0f}% | "
      f"{100*ev['success_rate']:.0f}% / {100*ev['collision_rate']:.0f}% | {last['updates']:,} |")
PY
done
