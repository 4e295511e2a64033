//! `psac sweep` on the command line: the whole sweep on this machine, or one of its stages
//! (`plan`, `run --trial I`, `collect`, `score`), with the results table and how to continue
//! an interrupted stage.

use crate::app::args::Device;
use crate::app::args::{DeviceArgs, SweepAction};
use crate::app::error::{Error, InputError};
use psac::sweep;
use std::path::PathBuf;

/// An interrupted sweep stage says how to continue it (finished trials are kept, the run in
/// progress has its checkpoint).
fn resumable(e: psac::train::TrainError, again: &str) -> Error {
    match e {
        psac::train::TrainError::Interrupted { .. } => Error::Interrupted(format!(
            "interrupted; finished trials are kept and the run in progress is checkpointed: \
             continue with `{again}`"
        )),
        other => other.into(),
    }
}

/// `--threads`: this process's grant (checked as run.threads is), before any trial loads.
fn grant(threads: Option<usize>) -> Result<(), Error> {
    if let Some(n) = threads {
        let max = psac::config::MAX_THREADS;
        if n > max {
            return Err(InputError::new(
                "--threads",
                n,
                format!("must be at most {max} (0 = every core)"),
            )
            .into());
        }
        psac::train::threads::use_count(n);
    }
    Ok(())
}

/// The sweep's outcome on stdout: counts, the five best trials, the files written.
fn table(out: &std::path::Path, results: &[sweep::TrialResult]) {
    let done = results
        .iter()
        .filter(|r| r.status == sweep::Status::Done)
        .count();
    let bad = results
        .iter()
        .filter(|r| r.status == sweep::Status::Nonfinite)
        .count();
    let mut best: Vec<&sweep::TrialResult> = results
        .iter()
        .filter(|r| r.final_avg_ep_ret.is_some())
        .collect();
    best.sort_by(|a, b| {
        b.final_avg_ep_ret
            .partial_cmp(&a.final_avg_ep_ret)
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    println!(
        "{} trials: {done} done, {bad} stopped (non-finite), {} pending",
        results.len(),
        results.len() - done - bad
    );
    if !best.is_empty() {
        println!(
            "top {} of {} by final AverageEpRet (the last epoch's):",
            best.len().min(5),
            best.len()
        );
    }
    for r in best.iter().take(5) {
        let p: Vec<String> = r.params.iter().map(|(k, v)| format!("{k}={v}")).collect();
        println!(
            "  trial {:>4}  seed {:>3}  final AverageEpRet {:>10.3}  success {}  {}",
            r.trial,
            r.seed,
            r.final_avg_ep_ret.unwrap_or(f64::NAN),
            r.final_success_rate
                .map_or("-".into(), |s| format!("{:.0}%", 100.0 * s)),
            p.join(" ")
        );
    }
    println!("wrote {}/{{sweep.csv,sweep.png}}", out.display());
}

/// `psac sweep score DIR`: one trial's score on stdout (`--metric`, or all of them as JSON).
fn score(dir: &std::path::Path, metric: &str, json: bool) -> Result<(), Error> {
    let r = sweep::score(dir)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&r).expect("plain data"));
        return Ok(());
    }
    let v = match metric {
        "final_avg_ep_ret" => r.final_avg_ep_ret,
        "final_success_rate" => r.final_success_rate,
        "steps_to_90" => r.steps_to_90.map(|s| s as f64),
        other => {
            return Err(InputError::new(
                "--metric",
                other,
                "must be final_avg_ep_ret, final_success_rate or steps_to_90",
            )
            .into())
        }
    };
    match v {
        Some(v) => {
            println!("{v}");
            Ok(())
        }
        None => Err(Error::Failed(anyhow::anyhow!(
            "{}: {metric} is undefined (no episode ended, or the level was never reached)",
            dir.display()
        ))),
    }
}

/// `psac sweep [STAGE]`: opens the device, runs the stage and prints its outcome.
pub fn run(
    action: Option<SweepAction>,
    config: Option<PathBuf>,
    out: Option<PathBuf>,
    set: &[String],
    threads: Option<usize>,
    device: DeviceArgs,
) -> Result<(), Error> {
    grant(threads)?;
    let log = |m: &str| eprintln!("{m}");
    match action {
        None => {
            let Some(file) = config else {
                return Err(InputError::about(
                    "psac sweep",
                    "needs --config SWEEP.toml (or one of plan, run, collect, score)",
                )
                .into());
            };
            let out = out.unwrap_or_else(|| {
                PathBuf::from(format!(
                    "runs/sweep-{}",
                    file.file_stem()
                        .map_or("sweep".into(), |s| s.to_string_lossy())
                ))
            });
            let backend = device.backend(Device::Auto)?;
            psac::train::stop_on_signals();
            let sets: String = set.iter().map(|s| format!(" --set {s}")).collect();
            let results = sweep::sweep(&file, &out, set, &backend, &log).map_err(|e| {
                resumable(
                    e,
                    &format!(
                        "psac sweep --config {} --out {}{sets}",
                        file.display(),
                        out.display()
                    ),
                )
            })?;
            table(&out, &results);
            Ok(())
        }
        Some(SweepAction::Plan { config, out, set }) => {
            let m = sweep::plan(&config, &out, &set)?;
            println!(
                "planned {} trial(s) ({} batched run(s) for `psac sweep`) in {}; run one with `psac sweep run --out {} --trial I` (I = 0..{})",
                m.trials.len(),
                m.batches.len(),
                out.display(),
                out.display(),
                m.trials.len().saturating_sub(1)
            );
            Ok(())
        }
        Some(SweepAction::Run {
            out,
            trial,
            threads,
            device,
        }) => {
            grant(threads)?;
            let backend = device.backend(Device::Auto)?;
            psac::train::stop_on_signals();
            let r = sweep::run_trial(&out, trial, &backend, &log).map_err(|e| {
                resumable(
                    e,
                    &format!("psac sweep run --out {} --trial {trial}", out.display()),
                )
            })?;
            println!(
                "trial {}: {:?}, final AverageEpRet {}",
                r.trial,
                r.status,
                r.final_avg_ep_ret.map_or("-".into(), |v| format!("{v:.3}"))
            );
            Ok(())
        }
        Some(SweepAction::Collect { out }) => {
            let results = sweep::collect(&out)?;
            table(&out, &results);
            Ok(())
        }
        Some(SweepAction::Score { dir, metric, json }) => score(&dir, &metric, json),
    }
}
