#!/usr/bin/env bash
# Every exported per-seed policy of a comparison, judged deterministically (mean action) on all
# of its own training scenarios (the run's config as saved: scenario.count of them, one episode
# each, no --scenario-seed), beside its held-out success (compare.json) and the success of its
# sampled training episodes in the last epoch (metrics.jsonl): whether a gap between sampled and
# deterministic success is the action choice or the unseen scenarios.
#   scripts/train-scenarios.sh STUDY > STUDY/train-scenarios.md
# e.g. STUDY = docs/results/baselines-generalise. Methods without per-seed policy.safetensors
# are left out (named on stderr). About 5 s a policy on 2 cores for 1024 scenarios.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/lib.sh
private_runtime_dir
study=${1:?usage: scripts/train-scenarios.sh STUDY}
psac=$(psac_binary)
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
methods=$(python3 -c "import json, sys; print(' '.join(m['method'] for m in json.load(open(sys.argv[1]))['methods'] if m['method'] != 'pso'))" "$study/compare.json")
for m in $methods; do
  mkdir -p "$out/$m"
  for d in "$study/$m"/seed-*; do
    s=${d##*-}
    if [ ! -e "$d/policy.safetensors" ]; then
      echo "train-scenarios: $d has no policy.safetensors; left out" >&2
      continue
    fi
    n=$(python3 -c "import sys, tomllib; print(tomllib.load(open(sys.argv[1], 'rb'))['scenario']['count'])" "$d/config.toml")
    echo "train-scenarios: $m seed $s ($n scenarios) ..." >&2
    "$psac" eval --policy "$d/policy.safetensors" --config "$d/config.toml" --episodes "$n" \
      --device cpu --json --out "$out/eval-$m-$s" > "$out/$m/$s.json" 2>/dev/null
  done
done
python3 - "$study" "$out" $methods <<'PY'
import json, os, statistics, sys
study, out, methods = sys.argv[1], sys.argv[2], sys.argv[3:]
sys.path.insert(0, "scripts")
from seedstats import cell, mean_ci, pct
cmp = {m["method"]: m for m in json.load(open(os.path.join(study, "compare.json")))["methods"]}
print("# Deterministic success on the training scenarios")
print()
print(f"Regenerate: `scripts/train-scenarios.sh {study} > {study}/train-scenarios.md` (about 5 s a policy on 2 cores).")
print()
print("Each method's per-seed exported policy (`METHOD/seed-S/policy.safetensors`), judged deterministically (mean action) on every one of its own training scenarios, one episode each (`psac eval --policy FILE --config METHOD/seed-S/config.toml --episodes N`, N = `scenario.count`), beside its deterministic success on the held-out draw ([`report.md`](report.md)) and the success of its sampled training episodes in the last epoch (`metrics.jsonl`; the episodes the 16 instances finished in that epoch, a subset of the same training scenarios). Mean over seeds ± 95% t-interval (per seed).")
print()
print("| method | training scenarios, deterministic | collision | held-out, deterministic | last epoch's training episodes, sampled |")
print("|---|---|---|---|---|")
for m in methods:
    seeds = sorted(int(f.removesuffix(".json")) for f in os.listdir(os.path.join(out, m)))
    if not seeds:
        continue
    tr = [json.load(open(os.path.join(out, m, f"{s}.json"))) for s in seeds]
    ho = cmp[m].get("heldout") or []
    sampled = [json.loads(open(os.path.join(study, m, f"seed-{s}", "metrics.jsonl")).readlines()[-1]).get("success_rate") for s in seeds]
    samp = cell(sampled) if all(x is not None for x in sampled) else "n/a (no online episodes)"
    held = cell([h["success"]["rate"] for h in ho]) if ho else "n/a"
    print(f"| {m} | {cell([t['success_rate'] for t in tr])} | {pct(statistics.mean(t['collision_rate'] for t in tr))} | {held} | {samp} |")
PY
