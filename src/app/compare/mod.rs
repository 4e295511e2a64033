//! `psac compare`: PSO, D-SAC and P-SAC on the same scenarios, budget, networks and seeds;
//! `DIR/report.md`, `DIR/compare.json` and the figures.
//!
//! Per seed s (run.seed = base + s): PSO plans (its trajectory is the plan's waypoints replayed
//! in the env), D-SAC trains in `DIR/dsac/seed-s`, P-SAC in `DIR/psac/seed-s`, and both final
//! policies are evaluated deterministically. Finished runs are reused and unfinished ones resumed,
//! so an interrupted comparison continues where it stopped; a finished run keeps its final actor
//! in `seed-s/policy.safetensors`, so that it is reused from it where its checkpoint is gone (a
//! study committed without its checkpoints, then run again on a clone).
//!
//! The figures and `report.md` are written by `report.rs`; the command line's side (the flags,
//! the methods from `--method`) is [`command`].

pub mod command;
mod figures;
mod report;
mod run;

pub use run::compare;

use crate::app::heldout::Outcomes;
use psac::config::Config;
use psac::gpu::device::Backend;
use psac::train::eval::EvalReport;
use psac::train::metrics::{final_avg_ep_ret, steps_to, EpochRow};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// One method's row of the table.
#[derive(Debug, Clone, Serialize)]
pub struct MethodRow {
    /// pso, dsac or psac.
    pub method: String,
    /// Final AverageEpRet: each seed's last epoch's, then the mean over seeds.
    pub final_avg_ep_ret: f64,
    /// Half-width of its 95% confidence interval over seeds (Student t).
    pub ci95: f64,
    /// Env steps to the first epoch with a success, mean over the seeds that got there.
    pub steps_to_first_success: Option<f64>,
    /// Seeds that got there.
    pub seeds_with_success: usize,
    /// Env steps to the first epoch with ≥ 90% success, mean over the seeds that got there.
    pub steps_to_90pct_success: Option<f64>,
    /// Seeds that got there.
    pub seeds_at_90pct: usize,
    /// Half-width of the 95% CI of `steps_to_90pct_success` over those seeds (Student t).
    pub steps_to_90pct_ci95: Option<f64>,
    /// The same with every env transition before it counted: the pre-fill's (plan replays,
    /// corrective demonstrations, random rows) added to the online steps, mean over the
    /// seeds that got there.
    pub env_transitions_to_90pct_success: Option<f64>,
    /// What each seed used, mean over seeds: env transitions and gradient updates, online
    /// and before (P-SAC's pre-fill and pre-training), and PSO fitness evaluations.
    pub budget: Budget,
    /// Success rate of the evaluated (deterministic) trajectories, mean over seeds.
    pub eval_success_rate: f64,
    /// Collision rate of the evaluated trajectories, mean over seeds.
    pub eval_collision_rate: f64,
    /// Seeds whose evaluated policy succeeded in every episode with no collision.
    pub seeds_all_success: usize,
    /// Success rate with starts perturbed by U(±noise_eval_start_noise) per joint
    /// (`noise_eval_episodes` episodes per seed), mean over seeds (null for PSO).
    pub noisy_start_success_rate: Option<f64>,
    /// The same for the best seed (the one exported).
    pub noisy_start_success_rate_best: Option<f64>,
    /// The exported policy of the best seed (file name in DIR), for learners.
    pub policy: Option<String>,
    /// Which seed it is.
    pub best_seed: Option<u64>,
    /// Training success rate of the last epoch, mean over seeds (null for PSO).
    pub train_success_rate_last_epoch: Option<f64>,
    /// Path length of the evaluated trajectories (rad), mean over seeds.
    pub path_length: f64,
    /// Jerk of the evaluated trajectories, mean over seeds.
    pub jerk: f64,
    /// Wall time per seed (s), mean.
    pub wall_s: f64,
    /// Held-out scenarios (another scenario seed): success rate, when asked for.
    pub heldout_success_rate: Option<f64>,
    /// Held-out collision rate.
    pub heldout_collision_rate: Option<f64>,
    /// Per seed: the held-out scenarios' outcomes (`--heldout-seed`, `--heldout-scenarios`).
    pub heldout: Vec<Outcomes>,
    /// Per seed: the out-of-distribution scenarios' outcomes (`--ood`).
    pub ood: Vec<Outcomes>,
    /// Per seed: the policy on the selection draw (`--select-seed`), on which the exported
    /// seed is chosen, so that the held-out figures are not the ones it was chosen on.
    pub selection: Vec<Outcomes>,
    /// The exported policy on further draws of the training distribution (`--recheck-draws`):
    /// how far another draw's figures lie from the held-out ones.
    pub recheck: Vec<Recheck>,
}

/// The exported policy on one further held-out draw.
#[derive(Debug, Clone, Serialize)]
pub struct Recheck {
    /// The draw's scenario.random.seed.
    pub scenario_seed: u64,
    /// Its outcomes.
    pub outcomes: Outcomes,
}

/// `compare.json`.
#[derive(Debug, Clone, Serialize)]
pub struct CompareReport {
    /// The command line that produced it.
    pub command: String,
    /// Seeds per method.
    pub seeds: usize,
    /// run.seed of the first seed.
    pub first_seed: u64,
    /// Env steps per training run.
    pub env_steps: usize,
    /// The start noise (rad) of the noisy-start evaluation, and its episodes per seed.
    pub noise_eval_start_noise: f64,
    /// Episodes per seed.
    pub noise_eval_episodes: usize,
    /// One row per method.
    pub methods: Vec<MethodRow>,
    /// The build, machine and adapter that wrote it.
    pub provenance: psac::files::provenance::Provenance,
}

/// Mean and 95% CI half-width (Student t, n − 1 degrees of freedom) of `v`.
pub fn mean_ci95(v: &[f64]) -> (f64, f64) {
    let n = v.len();
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let mean = v.iter().sum::<f64>() / n as f64;
    if n == 1 {
        return (mean, f64::NAN);
    }
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    // Two-sided 97.5% quantiles of Student's t for 1..30 degrees of freedom, then the normal.
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    let t = T.get(n - 2).copied().unwrap_or(1.96);
    (mean, t * (var / n as f64).sqrt())
}

/// What a training run (or PSO alone) used; means over seeds in a [`MethodRow`]. A part a
/// run's files do not record (a P-SAC run from before the pre-fill counted its transitions)
/// is `None`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Budget {
    /// Env transitions of the online phase (per member).
    pub env_transitions_online: f64,
    /// Env transitions before it: P-SAC's plan replays, corrective demonstrations (kept or
    /// not) and random transitions; 0 for D-SAC.
    pub env_transitions_prefill: Option<f64>,
    /// Their sum.
    pub env_transitions_total: Option<f64>,
    /// Gradient updates of the online phase.
    pub updates_online: f64,
    /// Gradient updates before it (P-SAC's pre-training; 0 for D-SAC).
    pub updates_pretrain: Option<f64>,
    /// Their sum.
    pub updates_total: Option<f64>,
    /// PSO fitness evaluations (P-SAC's plans, or PSO alone).
    pub pso_evaluations: Option<f64>,
    /// The pre-fill's transitions are a lower bound: a `psac.json` from before they were
    /// counted, whose plan replays, kept corrective demonstrations and random rows are summed
    /// (the discarded demonstrations were not recorded).
    pub prefill_lower_bound: bool,
}

impl Budget {
    /// A learner's run in `dir` whose last epoch row is `last`: its `psac.json` (P-SAC's
    /// pre-fill report) where there is one.
    fn of_run(dir: &Path, last: Option<&EpochRow>) -> Budget {
        let online = last.map_or(0, |r| r.env_steps) as f64;
        let updates = last.map_or(0, |r| r.updates) as f64;
        let (prefill, lower_bound, pretrain, pso) =
            match psac::files::read_text(&dir.join("psac.json"), psac::files::TEXT_MAX) {
                Ok(text) => {
                    let v: serde_json::Value = serde_json::from_str(&text).unwrap_or_default();
                    let num = |k: &str| v.get(k).and_then(serde_json::Value::as_f64);
                    // Before the count: the kept rows, a lower bound.
                    let kept = || -> Option<f64> {
                        let replays: Option<f64> = v
                            .get("plans")?
                            .as_array()?
                            .iter()
                            .map(|p| p.get("transitions").and_then(serde_json::Value::as_f64))
                            .sum();
                        Some(replays? + num("corrective_rows")? + num("random")?)
                    };
                    let (prefill, lower_bound) = match num("env_transitions") {
                        Some(counted) => (Some(counted), false),
                        None => {
                            let k = kept();
                            (k, k.is_some())
                        }
                    };
                    (
                        prefill,
                        lower_bound,
                        num("pretrain_steps"),
                        num("pso_evaluations"),
                    )
                }
                Err(_) => (Some(0.0), false, Some(0.0), Some(0.0)),
            };
        Budget {
            env_transitions_online: online,
            env_transitions_prefill: prefill,
            env_transitions_total: prefill.map(|p| p + online),
            updates_online: updates,
            updates_pretrain: pretrain,
            updates_total: pretrain.map(|p| p + updates),
            pso_evaluations: pso,
            prefill_lower_bound: lower_bound,
        }
    }

    /// PSO alone: `evaluations` fitness evaluations, nothing learned.
    fn of_pso(evaluations: u64) -> Budget {
        Budget {
            env_transitions_prefill: Some(0.0),
            env_transitions_total: Some(0.0),
            updates_pretrain: Some(0.0),
            updates_total: Some(0.0),
            pso_evaluations: Some(evaluations as f64),
            ..Budget::default()
        }
    }

    /// The mean over `runs` (a part is known when every run knows it).
    fn mean(runs: &[Budget]) -> Budget {
        let n = runs.len().max(1) as f64;
        let all = |f: fn(&Budget) -> Option<f64>| -> Option<f64> {
            runs.iter().map(f).sum::<Option<f64>>().map(|s| s / n)
        };
        Budget {
            env_transitions_online: runs.iter().map(|b| b.env_transitions_online).sum::<f64>() / n,
            env_transitions_prefill: all(|b| b.env_transitions_prefill),
            env_transitions_total: all(|b| b.env_transitions_total),
            updates_online: runs.iter().map(|b| b.updates_online).sum::<f64>() / n,
            updates_pretrain: all(|b| b.updates_pretrain),
            updates_total: all(|b| b.updates_total),
            pso_evaluations: all(|b| b.pso_evaluations),
            prefill_lower_bound: runs.iter().any(|b| b.prefill_lower_bound),
        }
    }
}

struct SeedResult {
    budget: Budget,
    rows: Vec<EpochRow>,
    eval: EvalReport,
    heldout: Option<Outcomes>,
    ood: Option<Outcomes>,
    selection: Option<Outcomes>,
    noisy: Option<EvalReport>,
    wall_s: f64,
}

/// A learning method of the comparison: a name (its directory), a label, and its config (the
/// base config with the method's own file, if any, under the same --set overrides).
#[derive(Debug, Clone)]
pub struct Method {
    /// Directory and JSON name: dsac, psac, or the name given.
    pub name: String,
    /// Figure label.
    pub label: String,
    /// The config each seed starts from.
    pub config: Config,
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let v: Vec<f64> = v.collect();
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

fn opt_mean(v: Vec<Option<u64>>) -> (Option<f64>, usize) {
    let got: Vec<f64> = v.into_iter().flatten().map(|x| x as f64).collect();
    let n = got.len();
    ((n > 0).then(|| mean(got.into_iter())), n)
}

fn row_for(method: &str, seeds: &[SeedResult]) -> MethodRow {
    let finals: Vec<f64> = seeds
        .iter()
        .map(|s| final_avg_ep_ret(&s.rows).unwrap_or(0.0))
        .collect();
    let (m, ci) = mean_ci95(&finals);
    let (first, n_first) = opt_mean(seeds.iter().map(|s| steps_to(&s.rows, 0.0)).collect());
    let (ninety, n_ninety) = opt_mean(seeds.iter().map(|s| steps_to(&s.rows, 0.9)).collect());
    let at_90: Vec<f64> = seeds
        .iter()
        .filter_map(|s| steps_to(&s.rows, 0.9))
        .map(|x| x as f64)
        .collect();
    let ninety_ci = mean_ci95(&at_90).1;
    let to_90_total: Vec<f64> = seeds
        .iter()
        .filter_map(|s| {
            let prefill = s.budget.env_transitions_prefill?;
            steps_to(&s.rows, 0.9).map(|x| x as f64 + prefill)
        })
        .collect();
    let last_train: Vec<f64> = seeds
        .iter()
        .filter_map(|s| s.rows.iter().rev().find_map(|r| r.success_rate))
        .collect();
    MethodRow {
        method: method.into(),
        final_avg_ep_ret: m,
        ci95: ci,
        steps_to_first_success: first,
        seeds_with_success: n_first,
        steps_to_90pct_success: ninety,
        seeds_at_90pct: n_ninety,
        steps_to_90pct_ci95: ninety_ci.is_finite().then_some(ninety_ci),
        env_transitions_to_90pct_success: (!to_90_total.is_empty()
            && to_90_total.len() == n_ninety)
            .then(|| mean(to_90_total.into_iter())),
        budget: Budget::mean(&seeds.iter().map(|s| s.budget).collect::<Vec<_>>()),
        eval_success_rate: mean(seeds.iter().map(|s| s.eval.success_rate)),
        eval_collision_rate: mean(seeds.iter().map(|s| s.eval.collision_rate)),
        seeds_all_success: seeds
            .iter()
            .filter(|s| s.eval.success_rate == 1.0 && s.eval.collision_rate == 0.0)
            .count(),
        noisy_start_success_rate: seeds
            .iter()
            .map(|s| s.noisy.as_ref().map(|h| h.success_rate))
            .collect::<Option<Vec<f64>>>()
            .map(|v| mean(v.into_iter())),
        noisy_start_success_rate_best: None,
        policy: None,
        best_seed: None,
        train_success_rate_last_epoch: (!last_train.is_empty())
            .then(|| mean(last_train.into_iter())),
        path_length: mean(seeds.iter().map(|s| s.eval.mean_path_length)),
        jerk: mean(seeds.iter().map(|s| s.eval.mean_jerk)),
        wall_s: mean(seeds.iter().map(|s| s.wall_s)),
        heldout: seeds.iter().filter_map(|s| s.heldout.clone()).collect(),
        ood: seeds.iter().filter_map(|s| s.ood.clone()).collect(),
        selection: seeds.iter().filter_map(|s| s.selection.clone()).collect(),
        recheck: Vec::new(),
        heldout_success_rate: seeds
            .iter()
            .map(|s| s.heldout.as_ref().map(|h| h.success.rate))
            .collect::<Option<Vec<f64>>>()
            .map(|v| mean(v.into_iter())),
        heldout_collision_rate: seeds
            .iter()
            .map(|s| s.heldout.as_ref().map(|h| h.collision.rate))
            .collect::<Option<Vec<f64>>>()
            .map(|v| mean(v.into_iter())),
    }
}

/// What `psac compare` was asked.
pub struct CompareArgs<'a> {
    /// The base config (run.seed is the first seed).
    pub config: Config,
    /// Seeds per method.
    pub seeds: usize,
    /// Output directory.
    pub out: PathBuf,
    /// Scenario seed of a held-out evaluation set (randomised scenarios), if any.
    pub heldout_seed: Option<u64>,
    /// Scenarios of the held-out set (one episode each).
    pub heldout_scenarios: usize,
    /// Scenario seed of the selection draw (with a held-out set): the exported seed is the
    /// best on it, not on the held-out set.
    pub select_seed: Option<u64>,
    /// Further draws (scenario seeds [`recheck_seeds`]) the exported policies are evaluated
    /// on, with a held-out set.
    pub recheck_draws: usize,
    /// Overrides (`key=value`) of the out-of-distribution set, drawn like the held-out one
    /// from the distribution they change; empty = none.
    pub ood: Vec<String>,
    /// The learning methods, in order (D-SAC and P-SAC first; more from `--method`).
    pub methods: Vec<Method>,
    /// Start noise (rad) of the noisy-start evaluation of every final policy (0 = none).
    pub noise_eval: f64,
    /// Its episodes per seed.
    pub noise_eval_episodes: usize,
    /// The figures' sizes.
    pub preset: psac::plot::Preset,
    /// Where PSO and training run (one device for both).
    pub backend: &'a Backend,
    /// The command line, for the report.
    pub command: String,
    /// Progress messages.
    pub log: &'a dyn Fn(&str),
}

#[cfg(test)]
mod tests;
