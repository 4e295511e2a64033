#!/usr/bin/env bash
# What the online phase adds over cloning on the paper scenario: P-SAC stopped after its
# pre-fill and pre-training (`--env-steps 16`: one vector step, 4 updates, so the policy is
# the behaviour-cloned one) for seeds 0..N-1, beside P-SAC trained on for 10,240 online env
# steps (where it reaches 90% training success) on the same seeds and the committed P-SAC
# policy (64k online steps, the best of 5 seeds), each judged deterministically on 100 episodes
# from starts perturbed by U(±noise) per joint for each noise level:
#   scripts/bc-only.sh [SEEDS] > docs/results/paper/bc-only.md
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/lib.sh
private_runtime_dir
seeds=${1:-3}
psac=$(psac_binary)
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
rate() { # eval's JSON -> "success% / collision%"
  python3 -c "import json,sys; r=json.load(sys.stdin); print(f\"{100*r['success_rate']:.0f}% / {100*r['collision_rate']:.0f}%\")"
}
echo "# Behaviour cloning alone against P-SAC on the paper scenario"
echo
echo "Regenerate: \`scripts/bc-only.sh $seeds > docs/results/paper/bc-only.md\` (about a minute a seed on 2 cores)."
echo
echo "BC only: \`psac train --env-steps 16 --set run.seed=S\` with the default config (P-SAC's pre-fill, its 3,000 pre-training updates with the BC term, then one vector step of 16 env steps and 4 updates). P-SAC 10k: the same seeds (the same pre-fill and pre-training) trained on to 10,240 online env steps (\`--env-steps 10240\`: 2,560 + 3,000 updates). P-SAC committed: \`docs/results/paper/psac.safetensors\` (the best of 5 seeds, 64,000 online env steps, 16,000 + 3,000 updates). Each policy deterministic (mean action), 100 episodes per start noise, success / collision."
echo
echo "| policy | exact start (10 episodes) | start noise ±0.05 rad | start noise ±0.1 rad |"
echo "|---|---|---|---|"
for s in $(seq 0 $((seeds - 1))); do
  "$psac" train --env-steps 16 --set run.seed="$s" --out "$out/bc-$s" > /dev/null 2>&1
  exact=$("$psac" eval --checkpoint "$out/bc-$s" --json --out "$out/e-$s" 2>/dev/null | rate)
  n05=$("$psac" eval --checkpoint "$out/bc-$s" --set env.start_noise=0.05 --episodes 100 --json --out "$out/n05-$s" 2>/dev/null | rate)
  n10=$("$psac" eval --checkpoint "$out/bc-$s" --set env.start_noise=0.1 --episodes 100 --json --out "$out/n10-$s" 2>/dev/null | rate)
  echo "| BC only, seed $s | $exact | $n05 | $n10 |"
  "$psac" train --env-steps 10240 --set run.seed="$s" --out "$out/p10k-$s" > /dev/null 2>&1
  exact=$("$psac" eval --checkpoint "$out/p10k-$s" --json --out "$out/pe-$s" 2>/dev/null | rate)
  n05=$("$psac" eval --checkpoint "$out/p10k-$s" --set env.start_noise=0.05 --episodes 100 --json --out "$out/pn05-$s" 2>/dev/null | rate)
  n10=$("$psac" eval --checkpoint "$out/p10k-$s" --set env.start_noise=0.1 --episodes 100 --json --out "$out/pn10-$s" 2>/dev/null | rate)
  echo "| P-SAC 10k, seed $s | $exact | $n05 | $n10 |"
done
p=docs/results/paper/psac.safetensors
exact=$("$psac" eval --policy "$p" --json --out "$out/p" 2>/dev/null | rate)
n05=$("$psac" eval --policy "$p" --set env.start_noise=0.05 --episodes 100 --json --out "$out/p05" 2>/dev/null | rate)
n10=$("$psac" eval --policy "$p" --set env.start_noise=0.1 --episodes 100 --json --out "$out/p10" 2>/dev/null | rate)
echo "| P-SAC committed (best of 5, 64k) | $exact | $n05 | $n10 |"
