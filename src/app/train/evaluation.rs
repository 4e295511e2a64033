//! `psac eval`: a run's checkpoint or an exported policy, on its own scenarios or on a
//! held-out draw (and the planner's stages on it).

use super::{method_label, numbered_dir, same_episode_note};
use crate::app::args::Device;
use crate::app::args::{ConfigArgs, DeviceArgs};
use crate::app::emit;
use crate::app::error::{Error, InputError};
use crate::app::heldout::{self, HeldoutFlags};
use psac::config::Config;
use psac::env::Outcome;
use psac::run::Run;
use std::path::{Path, PathBuf};

/// The policy `psac eval` judges (a run's checkpoint, or an exported file under `args`'s
/// config), with its config, where its outputs go by default and its figures' label.
fn policy_source(
    checkpoint: Option<PathBuf>,
    policy: Option<PathBuf>,
    args: &ConfigArgs,
) -> Result<(Config, psac::sac::Sac, PathBuf, String), Error> {
    Ok(match (checkpoint, policy) {
        (Some(dir), _) => {
            let (config, sac) = psac::train::eval::load_policy(&dir, &args.overrides())?;
            psac::train::threads::use_threads(&config);
            let label = method_label(config.train.algo).to_string();
            (config, sac, dir.join("eval"), label)
        }
        (None, Some(file)) => {
            let (config, sac) = psac::train::policy::load_for(&file, &args.load()?)?;
            let name = file.file_name().map_or("?".into(), |n| n.to_string_lossy());
            (
                config,
                sac,
                PathBuf::from("runs/eval"),
                format!("policy {name}"),
            )
        }
        (None, None) => {
            return Err(
                InputError::about("psac eval", "needs --checkpoint DIR or --policy FILE").into(),
            )
        }
    })
}

/// The held-out report of `psac eval --scenarios N --scenario-seed S`: the policy's
/// outcomes `policy` and, with `--pso`, the swarm's on the same scenarios, written to
/// `heldout.json` in `out`.
fn heldout_report(
    run: &Run,
    policy: heldout::Outcomes,
    heldout: &HeldoutFlags,
    seed: u64,
    device: &DeviceArgs,
    out: &Path,
) -> Result<heldout::HeldoutReport, Error> {
    let episodes = policy.episodes;
    let pso = if heldout.pso {
        let backend = device.backend_for(Device::Auto, [&run.config])?;
        let plans = psac::plan::swarm::plan(&run.problem, run.swarms(), &backend, |_| {})?;
        let replayed = heldout::plan_episodes(run, &plans, episodes);
        Some(heldout::Outcomes::of(&replayed, plans.wall_s))
    } else {
        None
    };
    let held = heldout::HeldoutReport {
        scenario_seed: seed,
        scenarios: episodes,
        rejections: run.problem.rejections,
        policy,
        pso,
    };
    let json_text = serde_json::to_string_pretty(&held).expect("plain data");
    let path = out.join("heldout.json");
    psac::files::write_atomic(&path, (json_text + "\n").as_bytes())
        .map_err(|e| Error::failed(format!("{}: {e}", path.display())))?;
    Ok(held)
}

/// One line of an evaluation's outcome: success, collision, out of range, time-out, steps.
pub(super) fn eval_line(r: &psac::train::eval::EvalReport) -> String {
    let count = |o: Outcome| r.count_of(o);
    let steps = r
        .mean_steps_to_goal()
        .map_or("-".to_string(), |s| format!("{s:.1}"));
    format!(
        "success {}/{n}  collision {}/{n}  out of range {}/{n}  time-out {}/{n}  mean steps to the goal {steps}  mean return {:.2}",
        count(Outcome::Success),
        count(Outcome::Collision),
        count(Outcome::OutOfRange),
        count(Outcome::Timeout),
        r.mean_return,
        n = r.episodes
    )
}

/// The flags of `psac eval` besides the held-out ones, the device and the config.
#[derive(Debug, Clone, clap::Args)]
pub struct EvalFlags {
    /// The run directory (holds config.toml and checkpoint.bin).
    #[arg(long, value_name = "DIR", required_unless_present = "policy", conflicts_with_all = ["policy", "config"])]
    pub checkpoint: Option<PathBuf>,
    /// A policy written by `psac export` (safetensors), evaluated with no checkpoint.
    #[arg(long, value_name = "FILE")]
    pub policy: Option<PathBuf>,
    /// Episodes (default train.eval_episodes).
    #[arg(long, value_name = "E")]
    pub episodes: Option<usize>,
    /// Where the outputs go. Default: a fresh numbered directory, never an earlier one:
    /// DIR/eval-1, DIR/eval-2, ... for a checkpoint, runs/eval-1, ... for a policy file.
    #[arg(long, value_name = "OUT")]
    pub out: Option<PathBuf>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// `psac eval`: evaluates a run's checkpoint or an exported policy, writes the outputs and
/// prints the outcome (or JSON). With `--scenarios N --scenario-seed S`, on N fresh scenarios
/// (and with `--pso`, the swarm on the same ones), written to `heldout.json` as well.
pub fn eval(
    flags: EvalFlags,
    heldout: &HeldoutFlags,
    device: &DeviceArgs,
    args: &ConfigArgs,
) -> Result<(), Error> {
    let EvalFlags {
        checkpoint,
        policy,
        episodes,
        out,
        json,
    } = flags;
    let (config, sac, base, label) = policy_source(checkpoint, policy, args)?;
    let (config, episodes) = match (heldout.scenarios, heldout.scenario_seed) {
        (Some(n), Some(seed)) => (
            heldout::heldout_config(&config, "--scenario-seed", n, seed)?,
            n,
        ),
        _ => {
            let e = episodes.unwrap_or(config.train.eval_episodes);
            (config, e)
        }
    };
    if episodes == 0 {
        return Err(InputError::new("--episodes", 0, "must be at least 1").into());
    }
    psac::config::check_memory(
        &format!("--episodes {episodes}"),
        config.eval_bytes(episodes),
    )?;
    let run = Run::resolve(config.clone())?;
    // --out, else a fresh numbered directory (made once there is something to write).
    // A run's own directory is refused: the evaluation's files would replace the run's.
    let out_dir = |out: Option<PathBuf>| -> Result<PathBuf, Error> {
        match out {
            Some(o) => {
                psac::train::lock::refuse_run_dir("--out", &o)?;
                Ok(o)
            }
            None => Ok(numbered_dir(&base, "--out")?),
        }
    };
    if !heldout.planner.is_empty() {
        let out = out_dir(out)?;
        return crate::app::plan_eval::run(&run, &sac, heldout, &out, json);
    }
    let t0 = std::time::Instant::now();
    let report = psac::train::eval::evaluate(&run, &sac, episodes)?;
    let policy_s = t0.elapsed().as_secs_f64();
    let out = out_dir(out)?;
    psac::train::eval::write_eval(&out, &run, &report, &label).map_err(Error::failed)?;
    let note = if heldout.scenario_seed.is_none() {
        same_episode_note(&config)
    } else {
        ""
    };
    let mut text = format!(
        "{} episodes{note}: success {:.1}%  collision {:.1}%  mean return {:.2}  path length {:.3} rad  jerk {:.3e}\n{}\n",
        report.episodes,
        100.0 * report.success_rate,
        100.0 * report.collision_rate,
        report.mean_return,
        report.mean_path_length,
        report.mean_jerk,
        eval_line(&report),
    );
    if let Some(seed) = heldout.scenario_seed {
        let policy = heldout::Outcomes::of(&report, policy_s);
        let held = heldout_report(&run, policy, heldout, seed, device, &out)?;
        text += &format!(
            "held out ({} scenarios, scenario seed {seed}, 95% intervals):\n  policy  {}\n",
            held.scenarios,
            held.policy.line()
        );
        if let Some(p) = &held.pso {
            text += &format!("  pso     {}\n", p.line());
        }
        if json {
            emit(true, &held, String::new());
            return Ok(());
        }
    }
    text += &format!("wrote {}\n", out.display());
    emit(json, &report, text);
    Ok(())
}
