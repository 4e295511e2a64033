//! `report.md`, beside `compare.json` and the figures (`figures.rs`): the table, the held-out
//! and noisy-start results, the verdict and the config.

use super::{CompareArgs, CompareReport, MethodRow};
use crate::app::heldout::Outcomes;
use std::fmt::Write as _;

fn fmt_opt(x: Option<f64>, n: usize, of: usize) -> String {
    match x {
        Some(v) => format!("{v:.0} ({n}/{of})"),
        None => format!("never (0/{of})"),
    }
}

/// What each method used, every env transition and update counted (means over seeds), and
/// the steps to 90% counted both ways.
fn budget_table(s: &mut String, r: &CompareReport) {
    let n = |x: Option<f64>| x.map_or("unknown".to_string(), |v| format!("{v:.0}"));
    let _ = writeln!(
        s,
        "\nBudget per seed (means): env transitions online and before it (P-SAC's plan replays, \
         corrective demonstrations kept or not, random rows), gradient updates online and in \
         pre-training, PSO fitness evaluations; env steps to 90% training success counted online \
         and with every earlier transition added.{}\n",
        if r.methods.iter().any(|m| m.budget.prefill_lower_bound) {
            " A \"≥\" marks a run whose `psac.json` predates counting the pre-fill's transitions: \
             its plan replays, kept corrective demonstrations and random rows, the discarded \
             demonstrations left out."
        } else {
            ""
        }
    );
    let _ = writeln!(
        s,
        "| method | env transitions online | before online | total | updates online | pre-training | total | PSO evaluations | to 90%: online steps | to 90%: all transitions |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|");
    for m in &r.methods {
        let b = &m.budget;
        let at_least = |x: Option<f64>| {
            let v = n(x);
            if b.prefill_lower_bound && x.is_some() {
                format!("≥ {v}")
            } else {
                v
            }
        };
        let _ = writeln!(
            s,
            "| {} | {:.0} | {} | {} | {:.0} | {} | {} | {} | {} | {} |",
            m.method,
            b.env_transitions_online,
            at_least(b.env_transitions_prefill),
            at_least(b.env_transitions_total),
            b.updates_online,
            n(b.updates_pretrain),
            n(b.updates_total),
            n(b.pso_evaluations),
            m.steps_to_90pct_success
                .map_or("n/a".into(), |v| format!("{v:.0}")),
            m.env_transitions_to_90pct_success
                .map_or("n/a".into(), |v| at_least(Some(v))),
        );
    }
}

/// The held-out (and out-of-distribution) tables: one line per method and seed, rates with
/// their 95% Wilson intervals, and the seeds' mean.
fn heldout_tables(s: &mut String, a: &CompareArgs, r: &CompareReport, seed: u64) {
    type Of = fn(&MethodRow) -> &Vec<Outcomes>;
    let sets: [(&str, String, Of); 2] = [
        (
            "Held-out scenarios",
            format!(
                "{} scenarios drawn from the training distribution with scenario.random.seed = \
                 {seed} (one episode each)",
                a.heldout_scenarios
            ),
            |m| &m.heldout,
        ),
        (
            "Out of distribution",
            format!(
                "the same draw from the distribution changed by {} (reported, not tuned for)",
                a.ood
                    .iter()
                    .map(|o| format!("`{o}`"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            |m| &m.ood,
        ),
    ];
    for (title, what, of) in sets {
        if r.methods.iter().all(|m| of(m).is_empty()) {
            continue;
        }
        let _ = writeln!(
            s,
            "\n### {title}\n\n{what}; the deterministic policy (mean action), PSO's plan \
             replayed in the env. Rates with 95% Wilson intervals; time per episode: the \
             policy's inference and env steps, PSO's planning per scenario.\n"
        );
        let _ = writeln!(
            s,
            "| method | seed | success | collision | out of range | time-out | steps to the goal | time per episode |\n|---|---|---|---|---|---|---|---|"
        );
        for m in &r.methods {
            let list = of(m);
            for (k, o) in list.iter().enumerate() {
                let seed = r.first_seed + k as u64;
                let _ = writeln!(
                    s,
                    "| {} | {seed}{} | {} | {} | {} | {} | {} | {:.2} ms |",
                    m.method,
                    if m.best_seed == Some(seed) {
                        " (exported)"
                    } else {
                        ""
                    },
                    o.success,
                    o.collision,
                    o.out_of_range,
                    o.timeout,
                    o.mean_steps_to_goal
                        .map_or("-".to_string(), |x| format!("{x:.1}")),
                    1e3 * o.seconds_per_episode
                );
            }
            if list.len() > 1 {
                let mean = |f: fn(&Outcomes) -> f64| {
                    100.0 * list.iter().map(f).sum::<f64>() / list.len() as f64
                };
                let _ = writeln!(
                    s,
                    "| {} | mean | {:.1}% | {:.1}% | {:.1}% | {:.1}% | | |",
                    m.method,
                    mean(|o| o.success.rate),
                    mean(|o| o.collision.rate),
                    mean(|o| o.out_of_range.rate),
                    mean(|o| o.timeout.rate),
                );
            }
        }
    }
}

/// How the exported seeds were chosen (each seed on the selection draw) and how each exported
/// policy does on the further draws, beside its held-out interval.
fn selection_tables(s: &mut String, a: &CompareArgs, r: &CompareReport, heldout: u64) {
    let learners: Vec<&MethodRow> = r.methods.iter().filter(|m| m.policy.is_some()).collect();
    if let Some(v) = a
        .select_seed
        .filter(|_| learners.iter().any(|m| !m.selection.is_empty()))
    {
        let _ = writeln!(
            s,
            "\n### Choosing the exported policy\n\nEvery seed's policy also ran on a selection \
             draw: {} scenarios of the training distribution with scenario.random.seed = {v}. \
             The exported seed is the best there (successes, then collisions), so its held-out \
             figures above are not the ones it was chosen on.\n",
            a.heldout_scenarios
        );
        let _ = writeln!(
            s,
            "| method | seed | success | collision | time-out |\n|---|---|---|---|---|"
        );
        for m in &learners {
            for (k, o) in m.selection.iter().enumerate() {
                let seed = r.first_seed + k as u64;
                let mark = if m.best_seed == Some(seed) {
                    " (exported)"
                } else {
                    ""
                };
                let _ = writeln!(
                    s,
                    "| {} | {seed}{mark} | {} | {} | {} |",
                    m.method, o.success, o.collision, o.timeout
                );
            }
        }
    }
    if learners.iter().all(|m| m.recheck.is_empty()) {
        return;
    }
    let seeds: Vec<u64> = learners[0]
        .recheck
        .iter()
        .map(|c| c.scenario_seed)
        .collect();
    let _ = writeln!(
        s,
        "\n### The exported policies on other draws\n\nEach exported policy on {} further draws \
         of {} scenarios from the training distribution (scenario.random.seed = {}): the spread \
         of its figures from one draw to the next, and how many of those draws fall inside its \
         held-out 95% interval (seed {heldout}). `psac eval --policy FILE --config config.toml \
         --scenarios {} --scenario-seed S` reproduces any of them.\n",
        seeds.len(),
        a.heldout_scenarios,
        seeds
            .iter()
            .map(|x| x.to_string())
            .collect::<Vec<_>>()
            .join(", "),
        a.heldout_scenarios
    );
    let _ = writeln!(
        s,
        "| method | policy | held-out success | draws' success (min / mean / max) | inside | held-out collision | draws' collision (min / mean / max) | inside |\n|---|---|---|---|---|---|---|---|"
    );
    for m in &learners {
        let (Some(best), Some(file)) = (m.best_seed, &m.policy) else {
            continue;
        };
        let Some(held) = m.heldout.get((best - r.first_seed) as usize) else {
            continue;
        };
        let spread = |f: fn(&Outcomes) -> &crate::app::heldout::Rate| {
            let v: Vec<f64> = m.recheck.iter().map(|c| f(&c.outcomes).rate).collect();
            let (lo, hi) = (f(held).lo, f(held).hi);
            let below = v.iter().filter(|&&x| x < lo).count();
            let above = v.iter().filter(|&&x| x > hi).count();
            let inside = v.len() - below - above;
            let outside = match (below, above) {
                (0, 0) => String::new(),
                (b, 0) => format!(" ({b} below)"),
                (0, a) => format!(" ({a} above)"),
                (b, a) => format!(" ({b} below, {a} above)"),
            };
            let min = v.iter().copied().fold(f64::INFINITY, f64::min);
            let max = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let mean = v.iter().sum::<f64>() / v.len().max(1) as f64;
            (
                format!(
                    "{:.1}% / {:.1}% / {:.1}%",
                    100.0 * min,
                    100.0 * mean,
                    100.0 * max
                ),
                format!("{inside}/{}{outside}", v.len()),
            )
        };
        let (sv, si) = spread(|o| &o.success);
        let (cv, ci) = spread(|o| &o.collision);
        let _ = writeln!(
            s,
            "| {} | `{file}` (seed {best}) | {} | {sv} | {si} | {} | {cv} | {ci} |",
            m.method, held.success, held.collision
        );
    }
}

/// The main table: one row per method.
fn methods_table(s: &mut String, r: &CompareReport) {
    let _ = writeln!(
        s,
        "| method | final AverageEpRet (last epoch) ± 95% CI | env steps to first success | env steps to 90% success | \
         eval success | eval collision | seeds all-success | noisy-start success (mean / best seed) | last-epoch train success | path length (rad) | jerk | wall (s) |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|---|");
    for m in &r.methods {
        let pso = m.method == "pso";
        let _ = writeln!(
            s,
            "| {} | {:.1} ± {} | {} | {} | {:.0}% | {:.0}% | {} | {} | {} | {:.3} | {:.2e} | {:.1} |",
            m.method,
            m.final_avg_ep_ret,
            interval(m.ci95),
            if pso {
                "n/a".into()
            } else {
                fmt_opt(m.steps_to_first_success, m.seeds_with_success, r.seeds)
            },
            if pso {
                "n/a".into()
            } else {
                fmt_opt(m.steps_to_90pct_success, m.seeds_at_90pct, r.seeds)
                    + &m.steps_to_90pct_ci95
                        .map_or(String::new(), |c| format!(" ± {c:.0}"))
            },
            100.0 * m.eval_success_rate,
            100.0 * m.eval_collision_rate,
            if pso {
                "n/a".into()
            } else {
                format!("{}/{}", m.seeds_all_success, r.seeds)
            },
            match (m.noisy_start_success_rate, m.noisy_start_success_rate_best) {
                (Some(x), Some(b)) => format!("{:.0}% / {:.0}%", 100.0 * x, 100.0 * b),
                _ => "n/a".into(),
            },
            m.train_success_rate_last_epoch
                .map_or("n/a".into(), |v| format!("{:.0}%", 100.0 * v)),
            m.path_length,
            m.jerk,
            m.wall_s
        );
    }
}

/// P-SAC against D-SAC: steps to 90% success, and whether it ends higher and earlier.
fn verdict(s: &mut String, r: &CompareReport) {
    let d = r
        .methods
        .iter()
        .find(|m| m.method == "dsac")
        .unwrap_or(&r.methods[1]);
    let p = r
        .methods
        .iter()
        .find(|m| m.method == "psac")
        .unwrap_or(&r.methods[2]);
    if let (Some(dn), Some(pn)) = (d.steps_to_90pct_success, p.steps_to_90pct_success) {
        let _ = writeln!(
            s,
            "\nSteps to 90% training success: P-SAC {:.0} vs D-SAC {:.0} (ratio {:.2}).",
            pn,
            dn,
            pn / dn
        );
    } else if let (None, Some(pn)) = (d.steps_to_90pct_success, p.steps_to_90pct_success) {
        let _ = writeln!(
            s,
            "\nSteps to 90% training success: P-SAC {:.0}{} ({}/{} seeds); D-SAC never within the budget of {} ({:.2} of the budget for P-SAC).",
            pn,
            p.steps_to_90pct_ci95
                .map_or(String::new(), |c| format!(" ± {c:.0}")),
            p.seeds_at_90pct,
            r.seeds,
            r.env_steps,
            pn / r.env_steps as f64
        );
    }
    let earlier = match (p.steps_to_first_success, d.steps_to_first_success) {
        (Some(a), Some(b)) => a < b,
        (Some(_), None) => true,
        _ => false,
    };
    let _ = writeln!(s, "\n## Verdict\n");
    let _ = writeln!(
        s,
        "- Higher: {}",
        higher(
            (p.final_avg_ep_ret, p.ci95),
            (d.final_avg_ep_ret, d.ci95),
            r.seeds
        )
    );
    let _ = writeln!(
        s,
        "- Earlier: {} (first success: P-SAC {}, D-SAC {}).",
        if earlier { "yes" } else { "no" },
        fmt_opt(p.steps_to_first_success, p.seeds_with_success, r.seeds),
        fmt_opt(d.steps_to_first_success, d.seeds_with_success, r.seeds)
    );
}

/// The verdict's "Higher" line from P-SAC's and D-SAC's final AverageEpRet and 95% half-widths
/// over `seeds` seeds: yes only where the intervals do not overlap.
pub(super) fn higher(p: (f64, f64), d: (f64, f64), seeds: usize) -> String {
    // One seed has no interval (its half-width is not a number): nothing is shown either way.
    if !(p.1.is_finite() && d.1.is_finite()) {
        return format!(
            "not shown: {seeds} seed gives no 95% interval (P-SAC {:.1}, D-SAC {:.1}).",
            p.0, d.0
        );
    }
    if p.0 - p.1 > d.0 + d.1 {
        format!(
            "yes: P-SAC's final AverageEpRet {:.1} ± {:.1} lies above D-SAC's {:.1} ± {:.1} (the intervals do not overlap).",
            p.0, p.1, d.0, d.1
        )
    } else if d.0 - d.1 <= p.0 + p.1 {
        format!(
            "not shown: the 95% intervals overlap (P-SAC {:.1} ± {:.1}, D-SAC {:.1} ± {:.1}).",
            p.0, p.1, d.0, d.1
        )
    } else {
        format!(
            "no: D-SAC ends higher ({:.1} ± {:.1} vs P-SAC {:.1} ± {:.1}).",
            d.0, d.1, p.0, p.1
        )
    }
}

/// A 95% interval's half-width, or "n/a" where one seed gives none.
fn interval(ci95: f64) -> String {
    if ci95.is_finite() {
        format!("{ci95:.1}")
    } else {
        "n/a".into()
    }
}

pub(super) fn markdown(a: &CompareArgs, r: &CompareReport) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# PSO vs D-SAC vs P-SAC\n");
    let _ = writeln!(
        s,
        "Regenerate: `{}` (an interrupted comparison resumes).\n",
        r.command
    );
    let _ = writeln!(
        s,
        "{} seeds per method (run.seed = {}..{}), {} env steps per training run, {} env instances, \
         the same networks and hyperparameters for D-SAC and P-SAC. Produced by:\n\n```\n{}\n```\n",
        r.seeds,
        a.config.run.seed,
        a.config.run.seed + r.seeds as u64 - 1,
        r.env_steps,
        a.config.env.num_envs,
        r.command
    );
    let own: Vec<String> = a
        .methods
        .iter()
        .filter(|m| m.config.run.env_steps != r.env_steps)
        .map(|m| format!("{} {}", m.name, m.config.run.env_steps))
        .collect();
    if !own.is_empty() {
        let _ = writeln!(
            s,
            "Methods with a budget of their own (online env steps per training run): {}.\n",
            own.join(", ")
        );
    }
    let p = &r.provenance;
    let _ = writeln!(
        s,
        "Written by psac {} (commit {}, {}) on {} ({} threads), adapter {}.\n",
        p.psac_version, p.git_commit, p.rustc, p.cpu, p.threads, p.adapter
    );
    methods_table(&mut s, r);
    budget_table(&mut s, r);
    if let Some(h) = a.heldout_seed {
        heldout_tables(&mut s, a, r, h);
        selection_tables(&mut s, a, r, h);
    }
    if a.noise_eval > 0.0 {
        let _ = writeln!(
            s,
            "\nNoisy starts: every final policy also runs {} episodes from the start plus U(±{} rad) per joint (`env.start_noise`).",
            a.noise_eval_episodes, a.noise_eval
        );
    }
    verdict(&mut s, r);
    let _ = writeln!(
        s,
        "\nP-SAC's buffer starts with D1 and psac.random_transitions = {} random transitions and it takes \
         psac.pretrain_steps = {} gradient steps before its first env step; those are not counted in the \
         env-step budget. D-SAC spends train.learning_starts = {} of its budget on random actions.\n",
        a.config.psac.random_transitions, a.config.psac.pretrain_steps, a.config.train.learning_starts
    );
    let _ = writeln!(s, "Figures: `learning_curves.png` (mean ± 95% CI over seeds, the paper's Fig. 7), `joints.png` (Fig. 9), and per run `*/seed-*/eval/motion.png` (Fig. 8: a 3-D view and two projections, to scale) with the episode animated in `motion.gif` beside it (per-seed figures are regenerated by the command, not committed).\n");
    let _ = writeln!(s, "## Config\n\n```toml\n{}```", a.config.to_toml());
    s
}
