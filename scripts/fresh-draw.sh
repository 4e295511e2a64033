#!/usr/bin/env bash
# Judges a committed study's exported policies (and PSO) again on a fresh held-out draw, one
# used for nothing else, in distribution and out of it:
#   scripts/fresh-draw.sh docs/results/generalise SEED [--ood KEY=VALUE ...] [--variant NAME KEY=VALUE ...]
# Each policy runs under its own best seed's resolved config (compare.json's best_seed), on
# 256 scenarios drawn with scenario.random.seed = SEED: as trained, with the --ood overrides
# (out of distribution), and with each --variant's overrides (e.g. `--variant unshielded
# env.shield_margin=0`), with
# `psac eval --policy ... --scenarios 256 --scenario-seed SEED --pso --json`. Writes
# STUDY/fresh-draw-SEED.json and STUDY/fresh-draw-SEED.md.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/lib.sh
private_runtime_dir
study=$1
seed=$2
shift 2
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
# One file per set of overrides: "in" (none), "ood", and each variant.
: > "$out/sets-in"
sets="in"
ood=()
while [ "$#" -gt 0 ]; do
  case "$1" in
    --ood) ood+=("$2"); echo "$2" >> "$out/sets-ood"; shift 2 ;;
    --variant) echo "$3" >> "$out/sets-$2"; shift 3 ;;
    *) echo "scripts/fresh-draw.sh: expected --ood KEY=VALUE or --variant NAME KEY=VALUE, got $1" >&2; exit 2 ;;
  esac
done
for f in "$out"/sets-*; do
  n=${f##*/sets-}
  [ "$n" = in ] || sets="$sets $n"
done
psac=$(psac_binary)
methods=$(python3 -c "import json,sys; d=json.load(open(sys.argv[1])); print(' '.join(f\"{m['method']}:{m['best_seed']}\" for m in d['methods'] if m.get('policy')))" "$study/compare.json")
for ms in $methods; do
  m=${ms%%:*}
  s=${ms##*:}
  cfg="$study/$m/seed-$s/config.toml"
  for set in $sets; do
    extra=()
    while read -r kv; do extra+=(--set "$kv"); done < "$out/sets-$set"
    # PSO once per set (it does not depend on the policy).
    pso=()
    [ ! -e "$out/pso-$set" ] && pso=(--pso) && touch "$out/pso-$set"
    echo "fresh draw $seed: $m (seed $s), $set ..." >&2
    "$psac" eval --policy "$study/$m.safetensors" --config "$cfg" ${extra[@]+"${extra[@]}"} \
      --scenarios 256 --scenario-seed "$seed" "${pso[@]+"${pso[@]}"}" --device cpu --json \
      --out "$out/$m-$set" > "$out/$m-$set.json"
  done
done
python3 - "$study" "$seed" "$out" "$methods" "$sets" <<'PY'
import json, os, sys
study, seed, out, methods, sets = sys.argv[1:6]
sets = sets.split()
over = {st: open(os.path.join(out, f"sets-{st}")).read().split() for st in sets}
rows = {}
for ms in methods.split():
    m, s = ms.split(":")
    for st in sets:
        rows[(m, st)] = (int(s), json.load(open(os.path.join(out, f"{m}-{st}.json"))))
res = {"scenario_seed": int(seed), "scenarios": 256, "sets": over, "ood_overrides": over.get("ood", []),
       "results": [{"method": m, "best_seed": s, "set": st, **r} for (m, st), (s, r) in rows.items()]}
with open(os.path.join(study, f"fresh-draw-{seed}.json"), "w") as f:
    json.dump(res, f, indent=2)
    f.write("\n")
pct = lambda o: f"{100*o['rate']:.1f}% [{100*o['lo']:.1f}, {100*o['hi']:.1f}]"
cmd = f"scripts/fresh-draw.sh {study} {seed}" + "".join(f" --ood {x}" for x in over.get("ood", [])) + "".join(
    f" --variant {st} {x}" for st in sets if st not in ("in", "ood") for x in over[st])
lines = [f"# {os.path.basename(study)}: the exported policies on a fresh held-out draw (seed {seed})", "",
         f"Regenerate: `{cmd}` (it reads the committed policies and their seeds' configs; nothing is trained).", "",
         f"256 scenarios drawn with scenario.random.seed = {seed}, a draw used for nothing else: not for training "
         "(scenario.random.seed of the runs), not for choosing the exported seeds (the study chose them on its "
         "held-out draw), not for any setting. Each exported policy runs deterministically (mean action) under "
         "its best seed's resolved config; PSO's plan is replayed in the env. Rates with 95% Wilson intervals.", ""]
def title(st):
    if st == "in":
        return "In distribution, as trained"
    what = ", ".join(f"`{x}`" for x in over[st])
    return f"Out of distribution ({what})" if st == "ood" else f"{st} ({what})"
for st in sets:
    title_st = title(st)
    lines += [f"## {title_st}", "", "| method | exported seed | success | collision | out of range | time-out | steps to the goal |",
              "|---|---|---|---|---|---|---|"]
    pso = next(r for (m, s2), (_, r) in rows.items() if s2 == st and r.get("pso"))["pso"]
    steps = f"{pso['mean_steps_to_goal']:.1f}" if pso["mean_steps_to_goal"] else "-"
    lines.append(f"| pso | - | {pct(pso['success'])} | {pct(pso['collision'])} | {pct(pso['out_of_range'])} | {pct(pso['timeout'])} | {steps} |")
    for (m, s2), (s, r) in rows.items():
        if s2 != st:
            continue
        p = r["policy"]
        steps = f"{p['mean_steps_to_goal']:.1f}" if p["mean_steps_to_goal"] else "-"
        lines.append(f"| {m} | {s} | {pct(p['success'])} | {pct(p['collision'])} | {pct(p['out_of_range'])} | {pct(p['timeout'])} | {steps} |")
    lines.append("")
# What each exported seed's training used, from its run files (metrics.jsonl's last row,
# psac.json): env transitions of every kind, and gradient updates.
lines += ["## What the exported seeds were trained with", "",
          "| method | seed | online env steps | plan replays | corrective demonstrations | random rows | env transitions in all | updates (online + pre-training) |",
          "|---|---|---:|---:|---:|---:|---:|---:|"]
done = set()
old = False
for (m, _), (s, _) in rows.items():
    if m in done:
        continue
    done.add(m)
    d = os.path.join(study, m, f"seed-{s}")
    last = json.loads(open(os.path.join(d, "metrics.jsonl")).read().strip().splitlines()[-1])
    pj = os.path.join(d, "psac.json")
    pre = json.load(open(pj)) if os.path.exists(pj) else {}
    rand = pre.get("random", 0)
    if "env_transitions" in pre or not pre:
        # Counted: every replayed and every corrective episode's transitions, kept or not.
        plan, corr = pre.get("plan_replay_transitions", 0), pre.get("corrective_transitions", 0)
        total, mark = last["env_steps"] + pre.get("env_transitions", 0), ""
    else:
        # From before the count: the kept rows only, a lower bound.
        plan, corr, mark, old = pre.get("plan_rows", 0), pre.get("corrective_rows", 0), "≥ ", True
        total = last["env_steps"] + plan + corr + rand
    upd = f"{last['updates']:,} + {pre.get('pretrain_steps', 0):,}"
    lines.append(f"| {m} | {s} | {last['env_steps']:,} | {mark}{plan:,} | {mark}{corr:,} | {rand:,} | {mark}{total:,} | {upd} |")
lines += ["", "Plan replays and corrective demonstrations count every episode run in the env, the "
          "failed ones that were discarded too."]
if old:
    lines += ["A \"≥\" marks a run whose `psac.json` predates counting them: its kept rows only "
              "(`corrective_tried` episodes are recorded), a lower bound."]
lines += [""]
with open(os.path.join(study, f"fresh-draw-{seed}.md"), "w") as f:
    f.write("\n".join(lines))
print("\n".join(lines))
PY
