#!/usr/bin/env bash
# What the online phase adds over cloning on the 1–5-wire distribution: P-SAC stopped after
# its pre-fill and 17,000 pre-training updates (as many as P-SAC makes in all there; 16 online
# env steps), seeds 0..N-1, against P-SAC retrained from the committed study's resolved
# per-seed configs (docs/results/generalise-5wire/psac/seed-S/config.toml; the study keeps no
# per-seed policies). Each is judged on the study's held-out draw 1000 and on a fresh draw 5151
# used for nothing else: as trained (1 cm shield), out of distribution (6–8 wires, spread 0.8),
# and both without the shield:
#   scripts/bc-only-5wire.sh [SEEDS] > docs/results/generalise-5wire/bc-only-long.md
# The runs stay in runs/bc-only-5wire/seed-S and runs/psac-5wire/seed-S (their checkpoints and,
# under judged/, their evaluations); what is finished is reused.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/lib.sh
private_runtime_dir
seeds=${1:-3}
psac=$(psac_binary)
study=docs/results/generalise-5wire
draws=(1000 5151)
ood=(--set scenario.random.wires_min=6 --set scenario.random.wires_max=8 --set scenario.random.spread=0.8)
off=(--set env.shield_margin=0)
judge() { # RUN: four evals of its checkpoint on each draw -> RUN/judged/DRAW-{in,ood,off,ood-off}.json
  local r=$1 d k
  mkdir -p "$r/judged"
  for d in "${draws[@]}"; do
    for k in in ood off ood-off; do
      local f=$r/judged/$d-$k.json extra=()
      [ -s "$f" ] && continue
      case $k in ood) extra=("${ood[@]}") ;; off) extra=("${off[@]}") ;; ood-off) extra=("${ood[@]}" "${off[@]}") ;; esac
      "$psac" eval --checkpoint "$r" --scenarios 256 --scenario-seed "$d" --device cpu --json \
        ${extra[@]+"${extra[@]}"} > "$f.part" 2>/dev/null
      mv "$f.part" "$f"
    done
  done
}
train() { # DIR ARGS...: a run without a checkpoint (written when it has finished) starts again
  local d=$1
  shift
  if [ ! -e "$d/checkpoint.bin" ]; then
    echo "bc-only-5wire: training $d ..." >&2
    "$psac" train "$@" --device cpu --out "$d" --force > /dev/null 2>&1
  fi
}
for s in $(seq 0 $((seeds - 1))); do
  train "runs/bc-only-5wire/seed-$s" --config configs/generalise-5wire.toml --algo psac \
    --env-steps 16 --set run.epoch_env_steps=16 --set psac.pretrain_steps=17000 --seed "$s"
  train "runs/psac-5wire/seed-$s" --config "$study/psac/seed-$s/config.toml" --algo psac --seed "$s"
  echo "bc-only-5wire: judging seed $s ..." >&2
  judge "runs/bc-only-5wire/seed-$s"
  judge "runs/psac-5wire/seed-$s"
done
python3 - "$seeds" "$study" "${draws[@]}" <<'PY'
import json, os, statistics, sys
seeds, study, d0, d1 = int(sys.argv[1]), sys.argv[2], sys.argv[3], sys.argv[4]
sys.path.insert(0, "scripts")
from seedstats import cell, mean_ci, pct
S = range(seeds)
RUNS = {"bc": "runs/bc-only-5wire", "psac": "runs/psac-5wire"}
def load(n, d, k):
    m, s = n.split("-")
    return json.load(open(os.path.join(RUNS[m], f"seed-{s}", "judged", f"{d}-{k}.json")))["policy"]
def row(label, rs, trans, upd):
    s = [r["success"]["rate"] for r in rs]
    c = [r["collision"]["rate"] for r in rs]
    t = [r["timeout"]["rate"] for r in rs]
    return f"| {label} | {trans} | {upd} | {cell(s)} | {pct(statistics.mean(c))} | {pct(statistics.mean(t))} |"
def budget(run):
    j = [json.load(open(os.path.join(run, f"seed-{s}", "psac.json"))) for s in S]
    m = [json.loads(open(os.path.join(run, f"seed-{s}", "metrics.jsonl")).readlines()[-1]) for s in S]
    trans = statistics.mean(x["env_transitions"] + y["env_steps"] for x, y in zip(j, m))
    upd = statistics.mean(x["pretrain_steps"] + y["updates"] for x, y in zip(j, m))
    return f"{trans:,.0f}", f"{upd:,.0f}"
cmp = {m["method"]: m for m in json.load(open(os.path.join(study, "compare.json")))["methods"]}
p = cmp["psac"]
b = p["budget"]
bc_b = budget("runs/bc-only-5wire")
ps_b = budget("runs/psac-5wire")
settings = (
    ("in", "in distribution, 1 cm shield (as trained)", "heldout"),
    ("ood", "out of distribution (6–8 wires, spread 0.8), 1 cm shield", "ood"),
    ("off", "in distribution, no shield", None),
    ("ood-off", "out of distribution, no shield", None),
)
print("# Behaviour cloning alone against P-SAC on the 1–5-wire distribution")
print()
print(f"Regenerate: `scripts/bc-only-5wire.sh {seeds} > {study}/bc-only-long.md` (on 2 idle cores about 3 minutes to train a seed of either method and 4 to judge it, more when shared; finished runs in `runs/bc-only-5wire/` and `runs/psac-5wire/` are reused).")
print()
print("BC only: `psac train --config configs/generalise-5wire.toml --algo psac --env-steps 16 --set run.epoch_env_steps=16 --set psac.pretrain_steps=17000 --seed S` (what `configs/bc-only-long.toml` lays over a study's config): P-SAC's pre-fill of the 1024 training scenarios (PSO plans and corrective demonstrations), 17,000 pre-training updates with the BC term, as many as P-SAC makes in all here (1,000 before and 16,000 online), then one vector step of 16 instances.")
print(f"P-SAC: retrained from the committed study's resolved configs (`psac train --config {study}/psac/seed-S/config.toml --algo psac --seed S`), since the study keeps only its exported policy; its figures on the study's draw are given beside those in [`report.md`](report.md) (`compare.json`).")
print()
print(f"Judged deterministically (mean action), 256 scenarios a draw, on the study's held-out draw (scenario seed {d0}; nothing was chosen on it, in the study or here) and on a fresh draw (seed {d1}, used for nothing else); mean over {seeds} seeds ± 95% t-interval (per seed). Env transitions and updates in all, a seed (the pre-fill's plan replays, corrective demonstrations kept or not and random rows, plus the online steps).")
for d in (d0, d1):
    print()
    print(f"## Scenario seed {d}" + (" (the study's held-out draw)" if d == d0 else " (fresh)"))
    print()
    print("| method | env transitions | updates | success | collision | time-out |")
    print("|---|---|---|---|---|---|")
    for k, name, key in settings:
        print(f"| **{name}** | | | | | |")
        if d == d0 and key:
            print(row("P-SAC, the study's runs (compare.json)", p[key], f"{b['env_transitions_total']:,.0f}", f"{b['updates_total']:,.0f}"))
        print(row("P-SAC, retrained", [load(f"psac-{s}", d, k) for s in S], *ps_b))
        print(row("BC only, 17,000 updates", [load(f"bc-{s}", d, k) for s in S], *bc_b))
print()
print("## Both draws together, P-SAC minus BC")
print()
print("Success in percentage points, per seed pair (seed s against seed s), over the 512 episodes of both draws a seed.")
print()
print("| setting | P-SAC | BC only | difference (per seed) |")
print("|---|---|---|---|")
for k, name, _ in settings:
    def both(n):
        a, c = load(n, d0, k), load(n, d1, k)
        return (a["success"]["count"] + c["success"]["count"]) / (a["episodes"] + c["episodes"])
    ps = [both(f"psac-{s}") for s in S]
    bc = [both(f"bc-{s}") for s in S]
    diff = ", ".join(f"{100 * (a - c):+.1f}" for a, c in zip(ps, bc))
    print(f"| {name} | {mean_ci(ps)} | {mean_ci(bc)} | {diff} |")
PY
