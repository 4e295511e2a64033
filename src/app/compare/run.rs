//! The comparison's runs: each learning method's seeds trained (or resumed) and evaluated,
//! PSO's plans, the rows and the report.

use super::figures::figures;
use super::report::markdown;
use super::{row_for, Budget, CompareArgs, CompareReport, Method, MethodRow, Recheck, SeedResult};
use crate::app::error::Error;
use crate::app::heldout::Outcomes;
use psac::config::{Algo, Config};
use psac::run::Run;
use psac::train::eval::{evaluate, write_eval};
use psac::train::metrics::{final_avg_ep_ret, read_rows, EpochRow};
use std::path::Path;

/// The held-out set of `config` drawn with scenario seed `seed` (`a.heldout_scenarios`
/// scenarios), and the out-of-distribution set: the same draw with `a.ood`'s overrides.
fn heldout_sets(
    a: &CompareArgs,
    config: &Config,
    seed: u64,
) -> Result<(Config, Option<Config>), Error> {
    let held =
        crate::app::heldout::heldout_config(config, "--heldout-seed", a.heldout_scenarios, seed)?;
    if a.ood.is_empty() {
        return Ok((held, None));
    }
    let ood = Config::from_toml_str(&held.to_toml(), "--ood", &a.ood)?;
    ood.validate()?;
    Ok((held, Some(ood)))
}

/// How `judge` (a policy's episodes or PSO's plans on a set's config) does on the held-out
/// set and the out-of-distribution set of `config` ([`heldout_sets`]); none without
/// `--heldout-seed`.
fn heldout_outcomes(
    a: &CompareArgs,
    config: &Config,
    judge: impl Fn(&Config) -> Result<Outcomes, Error>,
) -> Result<(Option<Outcomes>, Option<Outcomes>), Error> {
    let Some(seed) = a.heldout_seed else {
        return Ok((None, None));
    };
    let (held, ood) = heldout_sets(a, config, seed)?;
    let ood = ood.as_ref().map(&judge).transpose()?;
    Ok((Some(judge(&held)?), ood))
}

/// The scenario seeds of `draws` further draws: those after `heldout`, less the selection
/// draw's and the training draw's (`train`).
pub fn recheck_seeds(heldout: u64, select: Option<u64>, train: u64, draws: usize) -> Vec<u64> {
    (1..)
        .map(|k| heldout.wrapping_add(k))
        .filter(|&s| Some(s) != select && s != train && s != heldout)
        .take(draws)
        .collect()
}

/// `sac` on every scenario of `c` (one episode each), timed.
fn policy_on(c: &Config, sac: &psac::sac::Sac) -> Result<Outcomes, Error> {
    let run = Run::resolve(c.clone())?;
    let t0 = std::time::Instant::now();
    let r = evaluate(&run, sac, c.scenario.count)?;
    Ok(Outcomes::of(&r, t0.elapsed().as_secs_f64()))
}

/// `sac` on the `a.heldout_scenarios` scenarios of `config`'s distribution drawn with scenario
/// seed `seed` (given by `flag`).
fn policy_outcomes(
    a: &CompareArgs,
    config: &Config,
    sac: &psac::sac::Sac,
    flag: &str,
    seed: u64,
) -> Result<Outcomes, Error> {
    let c = crate::app::heldout::heldout_config(config, flag, a.heldout_scenarios, seed)?;
    policy_on(&c, sac)
}

fn seed_config(base: &Config, dir: &Path, seed: u64, algo: Algo) -> Config {
    let mut c = base.clone();
    c.run.seed = seed;
    c.run.out_dir = dir.to_path_buf();
    c.train.algo = algo;
    c
}

/// A finished seed's actor, in the exported policy format, beside its metrics: a study commits
/// it where it does not commit the checkpoint (tens of MB), so that a clone of the study, or a
/// machine that lost its checkpoints, reuses the finished run instead of training it again.
pub const SEED_POLICY: &str = "policy.safetensors";

/// Whether the run in `dir` reached `budget` and its policy is there (its checkpoint, or the
/// [`SEED_POLICY`] written when it finished).
fn is_finished(dir: &Path, budget: usize) -> bool {
    read_rows(dir).is_ok_and(|rows| rows.last().is_some_and(|r| r.env_steps as usize >= budget))
        && (dir.join("checkpoint.bin").is_file() || dir.join(SEED_POLICY).is_file())
}

/// The final policy of the finished run in `dir`: from its checkpoint when there is one (and
/// then written as [`SEED_POLICY`] if it is not yet), else from [`SEED_POLICY`].
fn seed_policy(dir: &Path) -> Result<psac::sac::Sac, Error> {
    let file = dir.join(SEED_POLICY);
    if dir.join("checkpoint.bin").is_file() {
        let (_, sac) = psac::train::eval::load_policy(dir, &[])?;
        if !file.is_file() {
            psac::train::policy::export(&sac, &file).map_err(Error::failed)?;
        }
        return Ok(sac);
    }
    let config = Config::load(Some(&dir.join("config.toml")), &[])?;
    Ok(psac::train::policy::load(&file, &config)?)
}

/// Runs the comparison and writes its outputs; returns the report.
pub fn compare(a: &CompareArgs) -> Result<CompareReport, Error> {
    let budget = a.config.run.env_steps;
    std::fs::create_dir_all(&a.out)
        .map_err(|e| Error::failed(format!("{}: {e}", a.out.display())))?;
    let text = psac::files::provenance::Provenance::here(&a.backend.describe()).toml_comment()
        + &a.config.to_toml();
    psac::files::write_atomic(&a.out.join("config.toml"), text.as_bytes())
        .map_err(Error::failed)?;
    let base_seed = a.config.run.seed;
    let mut pso_results = Vec::new();
    let mut results: Vec<(Method, Vec<SeedResult>)> =
        a.methods.iter().map(|m| (m.clone(), Vec::new())).collect();
    for s in 0..a.seeds as u64 {
        let seed = base_seed + s;
        for (method, list) in results.iter_mut() {
            list.push(learned_seed(a, method, s, seed)?);
        }
        pso_results.push(pso_seed(a, s, seed)?);
    }
    let mut methods = vec![row_for("pso", &pso_results)];
    // PSO does not learn from env steps: no learning-curve figures for it.
    let pso = &mut methods[0];
    pso.train_success_rate_last_epoch = None;
    (pso.steps_to_first_success, pso.seeds_with_success) = (None, 0);
    (pso.steps_to_90pct_success, pso.seeds_at_90pct) = (None, 0);
    pso.steps_to_90pct_ci95 = None;
    pso.env_transitions_to_90pct_success = None;
    for (method, list) in &results {
        methods.push(method_row(a, method, list)?);
    }
    let report = CompareReport {
        command: a.command.clone(),
        seeds: a.seeds,
        first_seed: base_seed,
        env_steps: budget,
        noise_eval_start_noise: a.noise_eval,
        noise_eval_episodes: a.noise_eval_episodes,
        methods,
        provenance: psac::files::provenance::Provenance::here(&a.backend.describe()),
    };
    let json = serde_json::to_string_pretty(&report).expect("plain data");
    psac::files::write_atomic(&a.out.join("compare.json"), (json + "\n").as_bytes())
        .map_err(Error::failed)?;
    let curves = super::figures::Curves {
        learners: results
            .iter()
            .map(|(m, list)| {
                (
                    m.label.clone(),
                    list.iter().map(|s| s.rows.clone()).collect(),
                )
            })
            .collect(),
        paths: std::iter::once(("PSO".to_string(), pso_results[0].eval.path0.clone()))
            .chain(
                results
                    .iter()
                    .map(|(m, list)| (m.label.clone(), list[0].eval.path0.clone())),
            )
            .collect(),
    };
    figures(&a.out, a.preset, &curves).map_err(Error::failed)?;
    let md = markdown(a, &report);
    psac::files::write_atomic(&a.out.join("report.md"), md.as_bytes()).map_err(Error::failed)?;
    Ok(report)
}

/// Trains (or resumes, or reuses) `method`'s run of seed `s` (run.seed `seed`) in
/// `DIR/<method>/seed-s` and evaluates its final policy. Its budget is the method's own
/// `run.env_steps` (a method file may give a baseline more, e.g. D-SAC at 3×).
fn learned_seed(a: &CompareArgs, method: &Method, s: u64, seed: u64) -> Result<SeedResult, Error> {
    let budget = method.config.run.env_steps;
    let name = method.name.as_str();
    let dir = a.out.join(name).join(format!("seed-{s}"));
    let algo = method.config.train.algo;
    let config = seed_config(&method.config, &dir, seed, algo);
    let run = Run::resolve(config.clone())?;
    if !is_finished(&dir, budget) {
        let resume = dir.join("checkpoint.bin").is_file();
        (a.log)(&format!(
            "{name} seed {seed}: {} ...",
            if resume { "resuming" } else { "training" }
        ));
        if !resume {
            let _ = std::fs::remove_dir_all(&dir);
        }
        let members = vec![run.member.clone()];
        // A signal stops the comparison, not just this run: the way on is to run the
        // same command again (it resumes this run and reuses the finished ones).
        let stopped = |e: psac::train::TrainError| {
            use psac::train::TrainError::{Interrupted, PrefillInterrupted};
            let when = match &e {
                Interrupted { epoch, .. } => {
                    format!("after epoch {epoch}, its checkpoint written")
                }
                PrefillInterrupted { stage, .. } => {
                    format!("during P-SAC's {stage}, nothing saved")
                }
                _ => return e.into(),
            };
            Error::Interrupted(format!(
                "psac compare stopped by a signal in {name} seed {seed} ({when}): run \
                 the same psac compare command again to continue the comparison"
            ))
        };
        let mut t =
            psac::psac::open_run(run.clone(), members, a.backend, resume).map_err(stopped)?;
        t.run(|_| {}).map_err(stopped)?;
    }
    let rows = read_rows(&dir).map_err(Error::failed)?;
    let sac = seed_policy(&dir)?;
    let eval = evaluate(&run, &sac, config.train.eval_episodes)?;
    write_eval(
        &dir.join("eval"),
        &run,
        &eval,
        &format!("{name} seed {seed}"),
    )
    .map_err(Error::failed)?;
    let (heldout, ood) = heldout_outcomes(a, &config, |c| policy_on(c, &sac))?;
    let selection = match (a.heldout_seed, a.select_seed) {
        (Some(_), Some(v)) => Some(policy_outcomes(a, &config, &sac, "--select-seed", v)?),
        _ => None,
    };
    let noisy = if a.noise_eval > 0.0 {
        let mut c = config.clone();
        c.env.start_noise = a.noise_eval;
        Some(evaluate(
            &Run::of(c, run.problem.clone()),
            &sac,
            a.noise_eval_episodes,
        )?)
    } else {
        None
    };
    let wall_s = rows.last().map_or(0.0, |r| r.wall_s);
    Ok(SeedResult {
        budget: Budget::of_run(&dir, rows.last()),
        rows,
        eval,
        heldout,
        ood,
        selection,
        noisy,
        wall_s,
    })
}

/// PSO's plans of seed `s` (run.seed `seed`), replayed in the env.
fn pso_seed(a: &CompareArgs, s: u64, seed: u64) -> Result<SeedResult, Error> {
    // PSO alone: its plan replayed in the env (the dataset D1's episode), on the scenarios
    // the policies are evaluated on (the first train.eval_episodes of the training ones:
    // a random draw's first scenarios do not depend on the count).
    (a.log)(&format!("pso seed {seed} ..."));
    let mut config = a.config.clone();
    config.run.seed = seed;
    let t0 = std::time::Instant::now();
    let mut evaluated = config.clone();
    evaluated.scenario.count = config.scenario.count.min(config.train.eval_episodes);
    // The swarm constants do not depend on the scenario count: the run of `evaluated` plans
    // as `config`'s would.
    let run = Run::resolve(evaluated)?;
    let report = psac::plan::swarm::plan(&run.problem, run.swarms(), a.backend, |_| {})?;
    let eval = crate::app::heldout::plan_episodes(&run, &report, config.train.eval_episodes);
    let wall_s = t0.elapsed().as_secs_f64();
    let pso_dir = a.out.join("pso").join(format!("seed-{s}"));
    write_eval(&pso_dir, &run, &eval, &format!("pso seed {seed}")).map_err(Error::failed)?;
    let (heldout, ood) = heldout_outcomes(a, &config, |c| {
        let run = Run::resolve(c.clone())?;
        let plans = psac::plan::swarm::plan(&run.problem, run.swarms(), a.backend, |_| {})?;
        let r = crate::app::heldout::plan_episodes(&run, &plans, c.scenario.count);
        Ok(Outcomes::of(&r, plans.wall_s))
    })?;
    // PSO does not learn: its "epochs" are the one replayed episode.
    let row = EpochRow {
        epoch: 1,
        member: 0,
        env_steps: 0,
        updates: 0,
        episodes: eval.episodes as u64,
        success_rate: Some(eval.success_rate),
        collision_rate: Some(eval.collision_rate),
        out_of_range_rate: None,
        timeout_rate: None,
        avg_ep_ret: Some(eval.mean_return),
        q_loss: None,
        pi_loss: None,
        alpha: None,
        entropy: None,
        updates_per_s: 0.0,
        env_steps_per_s: 0.0,
        wall_s,
        eval_success_rate: None,
        eval_return: None,
        unix_time: Some(psac::train::metrics::unix_now()),
    };
    Ok(SeedResult {
        budget: Budget::of_pso(report.evaluations),
        rows: vec![row],
        eval,
        heldout,
        ood,
        selection: None,
        noisy: None,
        wall_s,
    })
}

/// `method`'s row: its figures over the seeds, and its best seed's policy exported (and
/// judged again on further draws with `--recheck-draws`).
fn method_row(a: &CompareArgs, method: &Method, list: &[SeedResult]) -> Result<MethodRow, Error> {
    let base_seed = a.config.run.seed;
    let mut row = row_for(&method.name, list);
    // The best seed: most successes on the selection draw, then fewest collisions there
    // (with a held-out set: the selection draw is another draw than the held-out one, so
    // the held-out figures of the exported seed are not the ones it won on), then most
    // evaluated successes, then fewest collisions, then the best noisy-start success,
    // then the final AverageEpRet; its actor is exported.
    let key = |s: &SeedResult| {
        let chosen_on = s.selection.as_ref().or(s.heldout.as_ref());
        (
            chosen_on.map_or(0.0, |h| h.success.rate),
            chosen_on.map_or(0.0, |h| -h.collision.rate),
            s.eval.success_rate,
            -s.eval.collision_rate,
            s.noisy.as_ref().map_or(0.0, |n| n.success_rate),
            final_avg_ep_ret(&s.rows).unwrap_or(0.0),
        )
    };
    let best = (0..list.len())
        .max_by(|&i, &j| {
            key(&list[i])
                .partial_cmp(&key(&list[j]))
                .unwrap_or(std::cmp::Ordering::Equal)
        })
        .unwrap_or(0);
    let file = format!("{}.safetensors", method.name);
    let dir = a.out.join(&method.name).join(format!("seed-{best}"));
    let sac = seed_policy(&dir)?;
    psac::train::policy::export(&sac, &a.out.join(&file)).map_err(Error::failed)?;
    let best_seed = base_seed + best as u64;
    if let Some(h) = a.heldout_seed {
        let config = seed_config(&method.config, &dir, best_seed, method.config.train.algo);
        let train = config.scenario.random.seed;
        for s in recheck_seeds(h, a.select_seed, train, a.recheck_draws) {
            row.recheck.push(Recheck {
                scenario_seed: s,
                outcomes: policy_outcomes(a, &config, &sac, "--recheck-draws", s)?,
            });
        }
    }
    row.policy = Some(file);
    row.best_seed = Some(best_seed);
    row.noisy_start_success_rate_best = list[best].noisy.as_ref().map(|n| n.success_rate);
    Ok(row)
}
