#!/usr/bin/env bash
# The ablation on the paper scenario: from the default config remove one ingredient at a time
# (configs/ablation/no-*.toml, one-plan.toml; then the three found unnecessary at once,
# only-necessary.toml), and from the paper preset
# (configs/psac-paper.toml) add one at a time (configs/ablation/add-*.toml), then two at a
# time (configs/ablation/pair-*.toml: cloning with another of the default's settings; and
# triple-*.toml: the removals' necessary set on the preset's schedule, alone and with the
# default's pre-training or SAC schedule added), 3 seeds
# each (run.seed 0..2), every run judged as `psac compare` judges it (evaluation episodes,
# noisy starts). Three resumable comparisons, then the summary:
#   scripts/ablation.sh            # all three studies, then docs/results/ablation/report.md
#   scripts/ablation.sh remove     # (or add, or pairs) one of them, then the summary
#   scripts/ablation.sh report     # the summary alone, from the compare.json files
# The default's and the preset's own runs (seeds 0..2) are the paper study's
# (docs/results/paper/{psac,psac-paper}/seed-*), copied when present: the same configs and
# seeds train the same runs; every finished run keeps its policy (seed-s/policy.safetensors), so
# a clone reuses the committed ones. On 2 cores (measured) a removal run takes 5 to 8 minutes
# (30 runs: 3 to 4 hours), an addition about 2, a pair 2 to 5, the triple 1 and the triple
# with the schedule 2 (the pairs' study about an hour).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/lib.sh
private_runtime_dir
out=docs/results/ablation
mode=${1:-all}
case "$mode" in all | remove | add | pairs | report) ;; *) echo "usage: scripts/ablation.sh [remove|add|pairs|report]" >&2; exit 2 ;; esac
if [ "$mode" != report ]; then
  psac=$(psac_binary)
  mkdir -p "$out/remove" "$out/add" "$out/pairs"
  reuse() { # a finished run's directory of seeds -> the same method in a study
    for s in 0 1 2; do
      src=$1/seed-$s
      dst=$2/seed-$s
      if { [ -e "$src/checkpoint.bin" ] || [ -e "$src/policy.safetensors" ]; } && [ ! -e "$dst" ]; then
        mkdir -p "$2"
        cp -a "$src" "$dst"
      fi
    done
  }
  reuse docs/results/paper/psac "$out/remove/psac"
  reuse docs/results/paper/dsac "$out/remove/dsac"
  reuse docs/results/paper/psac-paper "$out/add/psac"
  # The pairs' base runs are the additions' (the same preset and seeds).
  reuse "$out/add/psac" "$out/pairs/psac"
  reuse "$out/add/dsac" "$out/pairs/dsac"
  methods() { # config files -> their --method NAME=FILE flags, one word a line
    for f in "$@"; do
      printf -- '--method\n%s=%s\n' "$(basename "$f" .toml)" "$f"
    done
  }
  mapfile -t removals < <(methods configs/ablation/no-*.toml configs/ablation/one-plan.toml \
    configs/ablation/only-necessary.toml)
  mapfile -t additions < <(methods configs/ablation/add-*.toml)
  mapfile -t pairs < <(methods configs/ablation/pair-*.toml configs/ablation/triple-*.toml)
  if [ "$mode" = all ] || [ "$mode" = remove ]; then
    "$psac" compare --seeds 3 --device cpu --out "$out/remove" "${removals[@]}"
  fi
  if [ "$mode" = all ] || [ "$mode" = add ]; then
    "$psac" compare --config configs/psac-paper.toml --seeds 3 --device cpu --out "$out/add" \
      "${additions[@]}"
  fi
  if [ "$mode" = all ] || [ "$mode" = pairs ]; then
    "$psac" compare --config configs/psac-paper.toml --seeds 3 --device cpu --out "$out/pairs" \
      "${pairs[@]}"
  fi
fi
python3 - "$out" <<'PY'
import json, os, sys
out = sys.argv[1]
lines = ["# Ablation on the paper scenario", "",
         "Regenerate: `scripts/ablation.sh` (three resumable `psac compare` runs, then this "
         "summary; `scripts/ablation.sh report` rewrites the summary alone). Each row: the seeds "
         "its study's command ran (run.seed 0, 1, ...), 64k online env steps, judged deterministically (the evaluation "
         "episodes from the exact start, and 100 episodes from starts perturbed by ±0.05 rad). "
         "Per-seed figures, budgets and the configs are in each study's `report.md`.", ""]
def study(name, title, base):
    path = os.path.join(out, name, "compare.json")
    if not os.path.exists(path):
        lines.extend([f"## {title}", "", f"(not run yet: {path} is missing)", ""])
        return
    d = json.load(open(path))
    lines.extend([f"## {title}", "", f"`{d['command']}`", "",
                  (f"1 seed (run.seed {d['first_seed']})." if d['seeds'] == 1 else
                   f"{d['seeds']} seeds (run.seed {d['first_seed']}..{d['first_seed'] + d['seeds'] - 1})."), "",
                  "| method | eval success | seeds all-success | noisy-start success | env steps to 90% (seeds) | final AverageEpRet ± 95% CI | env transitions in all | updates in all |",
                  "|---|---|---|---|---|---|---|---|"])
    for m in d["methods"]:
        if m["method"] == "pso":
            continue
        pct = lambda x: "-" if x is None else f"{100 * x:.0f}%"
        ci = lambda x: "n/a" if x is None else f"{x:.1f}"  # one seed: no interval
        steps = m.get("steps_to_90pct_success")
        reached = m.get("seeds_at_90pct")
        seeds = d["seeds"]
        at90 = "never" if steps is None else f"{steps:,.0f}"
        if reached is not None:
            at90 += f" ({reached}/{seeds})"
        b = m.get("budget", {})
        lb = "≥ " if b.get("prefill_lower_bound") else ""
        fmt = lambda x, mark="": "unknown" if x is None else f"{mark}{x:,.0f}"
        lines.append(
            f"| {base if m['method'] == 'psac' else m['method']} | {pct(m.get('eval_success_rate'))} "
            f"| {m.get('seeds_all_success', '-')}/{d['seeds']} | {pct(m.get('noisy_start_success_rate'))} "
            f"| {at90} "
            f"| {m.get('final_avg_ep_ret', float('nan')):.1f} ± {ci(m.get('ci95'))} "
            f"| {fmt(b.get('env_transitions_total'), lb)} | {fmt(b.get('updates_total'))} |")
    lines.append("")
study("remove", "Removed from the default, one at a time", "default (nothing removed)")
study("add", "Added to the paper preset, one at a time", "paper preset (nothing added)")
study("pairs", "Added to the paper preset, cloning and one more, then the necessary three at once",
      "paper preset (nothing added)")
findings = os.path.join(out, "findings.md")
if os.path.exists(findings):
    lines.extend(["## What it shows", "", open(findings).read().strip(), ""])
with open(os.path.join(out, "report.md"), "w") as f:
    f.write("\n".join(lines))
print("\n".join(lines))
PY
