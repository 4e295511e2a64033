#!/usr/bin/env python3
"""What every run of a committed `psac compare` study used: `python3 scripts/budget.py STUDY`.

Reads STUDY/compare.json (its methods and seeds) and each run's files, STUDY/METHOD/seed-S/
(metrics.jsonl's last row, psac.json when P-SAC pre-filled), and writes STUDY/budget.md: per
method and seed the online env steps, the pre-fill's env transitions (plan replays, corrective
demonstrations kept, random rows) and the gradient updates (online + pre-training), then the
mean over seeds. PSO's row counts its swarm evaluations.
"""
import json
import os
import sys


def main(study):
    c = json.load(open(os.path.join(study, "compare.json")))
    lines = [
        f"# {os.path.basename(os.path.normpath(study))}: env transitions and updates of every run",
        "",
        f"Regenerate: `python3 scripts/budget.py {study}` (reads the runs' `metrics.jsonl` and "
        "`psac.json`; nothing runs). The study itself: `" + c["command"] + "`.",
        "",
        "| method | seed | online env steps | plan replays | corrective demonstrations (kept; episodes tried) | random rows | env transitions in all | updates (online + pre-training) |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    means = []
    for m in c["methods"]:
        name = m["method"]
        if name == "pso":
            continue
        totals, updates = [], []
        for s in range(c["seeds"]):
            d = os.path.join(study, name, f"seed-{s}")
            if not os.path.isdir(d):
                continue
            last = json.loads(open(os.path.join(d, "metrics.jsonl")).read().strip().splitlines()[-1])
            pj = os.path.join(d, "psac.json")
            p = json.load(open(pj)) if os.path.exists(pj) else {}
            plan, corr, rand = p.get("plan_rows", 0), p.get("corrective_rows", 0), p.get("random", 0)
            tried = p.get("corrective_tried", 0)
            pre = p.get("pretrain_steps", 0)
            total = last["env_steps"] + plan + corr + rand
            totals.append(total)
            updates.append(last["updates"] + pre)
            lines.append(
                f"| {name} | {s} | {last['env_steps']:,} | {plan:,} | {corr:,} ({tried:,} episodes) | "
                f"{rand:,} | {total:,} | {last['updates']:,} + {pre:,} |"
            )
        if totals:
            means.append((name, sum(totals) / len(totals), sum(updates) / len(updates), len(totals)))
    lines += ["", "| method | seeds | mean env transitions in all | mean updates |", "|---|---:|---:|---:|"]
    for name, t, u, n in means:
        lines.append(f"| {name} | {n} | {t:,.0f} | {u:,.0f} |")
    lines += [
        "",
        "Corrective demonstrations that failed were run in the env and discarded. Runs whose "
        "`psac.json` predates counting their transitions record only the episodes tried, so the "
        "P-SAC totals above are lower bounds. PSO's plans are not env transitions: each scenario's "
        "swarm evaluates pso.population × pso.iterations trajectories.",
        "",
    ]
    with open(os.path.join(study, "budget.md"), "w") as f:
        f.write("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main(sys.argv[1])
