//! `psac train` (fresh or resumed, with its progress lines and the closing evaluation),
//! `psac eval` (a checkpoint or an exported policy), `psac export` and `psac plot`.

use super::progress_bar;
use crate::app::args::Device;
use crate::app::args::{ConfigArgs, DeviceArgs};
use crate::app::error::{Error, InputError};
use evaluation::eval_line;
use psac::config::Config;
use psac::run::Run;
use std::path::{Path, PathBuf};

/// Loads the config of `psac train`: fresh (`--config`, `--set`, `--out`) or resumed
/// (`DIR/config.toml` plus `--set`).
fn train_config(
    config: &ConfigArgs,
    out: Option<PathBuf>,
    resume: Option<&PathBuf>,
) -> Result<Config, Error> {
    let mut args = config.clone();
    if let Some(dir) = out.as_ref().or(resume) {
        args.set.push(format!(
            "run.out_dir={}",
            toml::Value::String(dir.display().to_string())
        ));
    }
    if let Some(dir) = resume {
        // The config the last checkpoint was written under (an extended budget included).
        let ckpt = dir.join("checkpoint.bin");
        if ckpt.is_file() {
            let text = psac::train::checkpoint::saved_config(&ckpt)
                .map_err(|e| InputError::about("--resume", e.to_string()))?;
            if !text.is_empty() {
                let name = ckpt.display().to_string();
                let c = Config::from_toml_str(&text, &name, &args.overrides())?;
                c.validate()?;
                psac::train::threads::use_threads(&c);
                // What the networks see cannot change within a run.
                let was = Config::from_toml_str(&text, &name, &[])?.env.observation;
                if was != c.env.observation {
                    return Err(InputError::new(
                        "env.observation",
                        c.env.observation.name(),
                        format!(
                            "the checkpoint was trained observing \"{}\" ({} values); a run \
                             keeps what it observes",
                            was.name(),
                            was.width()
                        ),
                    )
                    .into());
                }
                return Ok(c);
            }
        }
        let saved = dir.join("config.toml");
        if !saved.is_file() {
            return Err(InputError::new(
                "--resume",
                dir.display(),
                "no config.toml there (is it a psac train directory?)",
            )
            .into());
        }
        args.config = Some(saved);
    }
    Ok(args.load()?)
}

/// P-SAC's steps 1–2 (PSO plans → D1, the pre-training to come), with what they made on
/// stderr; a stop during planning removes the fresh run's files.
fn plan_prefill(
    run: &Run,
    backend: &psac::Backend,
    numbered: bool,
) -> Result<psac::psac::Prefill, Error> {
    let (config, problem) = (&run.config, &run.problem);
    eprintln!(
        "P-SAC: planning {} scenario(s) with PSO ({} swarm(s) each) ...",
        problem.scenarios.len(),
        config.psac.plans
    );
    let planned = psac::psac::Prefill::plan(run, backend);
    // A stop ends the swarm early: whatever it left is not a pre-fill.
    if psac::train::stop_asked() {
        return Err(prefill_stopped(config, numbered, "PSO planning"));
    }
    let p = planned?;
    let r = p.report();
    eprintln!(
        "P-SAC: PSO took {:.1} s on {}; D1 has {} transitions ({} from {} plan(s), {} rejected; {} corrective); {} random transitions; {} pre-training steps",
        r.pso_wall_s, r.pso_adapter, r.dataset, r.plan_rows, r.plans.len(), r.rejected_plans, r.corrective_rows, r.random, config.psac.pretrain_steps
    );
    Ok(p)
}

/// Trains `trainer` to its budget: a progress bar on a terminal, else one line per epoch.
fn run_with_progress(
    trainer: &mut psac::train::Trainer,
) -> Result<psac::train::TrainSummary, Error> {
    let config = &trainer.run.config;
    let algo = config.train.algo;
    let budget = config.run.env_steps as u64;
    let bar = progress_bar(budget, "train");
    bar.set_position(trainer.counters.env_steps);
    // On a terminal the bar; in a batch job (nohup, Slurm, Kubernetes) one line per epoch.
    let lines = !std::io::IsTerminal::is_terminal(&std::io::stderr());
    let started = std::time::Instant::now();
    let first = trainer.counters.env_steps;
    let warmup = match algo {
        psac::train::Algo::Dsac => config.train.learning_starts as u64,
        psac::train::Algo::Psac => 0,
    };
    let mut before = first;
    let summary = trainer.run(|r| {
        bar.set_position(r.env_steps);
        // No ETA before this process has stepped: there is nothing to estimate it from.
        let done = r.env_steps.saturating_sub(first);
        let eta = (done > 0).then(|| {
            let left = budget.saturating_sub(r.env_steps) as f64;
            started.elapsed().as_secs_f64() * left / done as f64
        });
        if lines {
            let msg = progress_line(r, budget, before < warmup, eta);
            tracing::info!(target: "psac::progress", "{msg}");
        } else {
            bar.set_message(bar_line(r, eta));
        }
        before = r.env_steps;
    });
    bar.finish_and_clear();
    Ok(summary?)
}

/// What the run did and wrote on stdout, with its policy judged as `psac eval` judges it.
fn report_trained(
    trainer: &psac::train::Trainer,
    summary: &psac::train::TrainSummary,
) -> Result<(), Error> {
    let config = &trainer.run.config;
    let algo = config.train.algo;
    let c = summary.counters;
    println!(
        "trained {} epochs: {} env steps, {} episodes, {} updates in {:.1} s on {}",
        c.epoch, c.env_steps, c.episodes, c.updates, c.wall_s, summary.backend
    );
    if let Some(r) = &summary.last {
        let f = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.3}"));
        println!(
            "last epoch: AverageEpRet {}  success {}  collision {}  Q loss {}  α {}",
            f(r.avg_ep_ret),
            f(r.success_rate),
            f(r.collision_rate),
            f(r.q_loss),
            f(r.alpha)
        );
    }
    // The trained policy, judged as `psac eval` judges it (deterministic, the CPU twin).
    let episodes = config.train.eval_episodes;
    let report = psac::train::eval::evaluate(&trainer.run, &trainer.sac, episodes)?;
    let out = summary.dir.join("eval");
    psac::train::eval::write_eval(&out, &trainer.run, &report, method_label(algo))
        .map_err(Error::failed)?;
    println!(
        "evaluated policy ({episodes} episodes, mean action{}): {}",
        same_episode_note(config),
        eval_line(&report)
    );
    let mut files = vec![
        "config.toml",
        "metrics.csv",
        "metrics.jsonl",
        "checkpoint.bin",
    ];
    if algo == psac::train::Algo::Psac {
        files.push("psac.json");
    }
    if trainer.best_policy_path(0).is_file() {
        files.push("best.safetensors");
    }
    println!(
        "wrote {}/{{{}}}, TensorBoard events in {}/ and the evaluation in {}/",
        summary.dir.display(),
        files.join(","),
        summary.dir.join("tb").display(),
        out.display()
    );
    println!(
        "next: psac plot {d}   psac eval --checkpoint {d}   psac export --checkpoint {d} --out policy.safetensors   tensorboard --logdir {d}/tb",
        d = summary.dir.display()
    );
    Ok(())
}

/// `psac train`: opens the run (P-SAC's pre-fill first on a fresh run), trains it to its
/// budget with a progress bar or lines, then evaluates the policy and says what it wrote.
pub fn train(
    algo: Option<psac::train::Algo>,
    config: &ConfigArgs,
    out: Option<PathBuf>,
    resume: Option<PathBuf>,
    force: bool,
    device: &DeviceArgs,
) -> Result<(), Error> {
    use psac::train::Trainer;
    let mut args = config.clone();
    if let (None, Some(algo)) = (&resume, algo) {
        args.set.push(format!(
            "train.algo={}",
            toml::Value::String(match algo {
                psac::train::Algo::Dsac => "dsac".into(),
                psac::train::Algo::Psac => "psac".into(),
            })
        ));
    }
    let mut config = train_config(&args, out.clone(), resume.as_ref())?;
    if out.is_none() && resume.is_none() {
        config.run.out_dir = numbered_dir(&config.run.out_dir, "run.out_dir")?;
    }
    // The directory is ours before anything is planned or written (P-SAC's PSO included).
    let _lock = psac::train::claim_run_dir(&config.run.out_dir, resume.is_some())?;
    if resume.is_none() {
        psac::train::lock::clear_leftovers(&config.run.out_dir, force)?;
    }
    // Signals are honoured from here on: during P-SAC's planning and pre-training too.
    psac::train::stop_on_signals();
    let algo = config.train.algo;
    let (budget, n) = (config.run.env_steps, config.env.num_envs);
    if !budget.is_multiple_of(n) {
        eprintln!(
            "run.env_steps = {budget} is not a multiple of env.num_envs = {n}: the run steps all \
             instances together and trains {} env steps",
            budget.div_ceil(n) * n
        );
    }
    // One device for PSO, the env kernels and burn (or none: the CPU path).
    let backend = device.backend_for(Device::Auto, [&config])?;
    let run = Run::resolve(config.clone())?;
    // P-SAC's steps 1–2 (PSO plans → D1 → pre-training) run for a fresh run only.
    let mut prefill = match (algo, &resume) {
        (psac::train::Algo::Psac, None) => Some(plan_prefill(&run, &backend, out.is_none())?),
        _ => None,
    };
    let mut trainer = match Trainer::open(
        run,
        &backend,
        resume.is_some(),
        prefill
            .as_mut()
            .map(|p| (p.rows(), p as &mut dyn psac::train::PrefillFn)),
    ) {
        Err(psac::train::TrainError::PrefillInterrupted { stage, .. }) => {
            return Err(prefill_stopped(&config, out.is_none(), stage));
        }
        other => other?,
    };
    eprintln!(
        "training {} on {} -> {}",
        match algo {
            psac::train::Algo::Dsac => "D-SAC",
            psac::train::Algo::Psac => "P-SAC",
        },
        trainer.env.backend(),
        trainer.dir.display()
    );
    psac::train::stop_on_signals();
    let summary = run_with_progress(&mut trainer)?;
    report_trained(&trainer, &summary)
}

/// A fresh run stopped by a signal during P-SAC's `stage`, before its first checkpoint: what
/// it wrote is removed (its directory too when the run numbered it), so that the same command
/// starts it afresh; exit 130.
fn prefill_stopped(config: &psac::config::Config, numbered: bool, stage: &'static str) -> Error {
    let dir = &config.run.out_dir;
    for f in ["config.toml", "psac.json"] {
        let _ = std::fs::remove_file(dir.join(f));
    }
    if numbered {
        // Its lock file too (this process holds the lock; the file may go), then the
        // directory only if that leaves it empty: anything else is not this run's to remove.
        let _ = std::fs::remove_file(dir.join(psac::train::lock::LOCK_FILE));
        let _ = std::fs::remove_dir(dir);
    }
    psac::train::TrainError::PrefillInterrupted {
        stage,
        dir: dir.display().to_string(),
    }
    .into()
}

/// The per-epoch progress line: epoch, env steps, outcome rates, AverageEpRet, rates, ETA
/// (and the eval columns when the epoch was evaluated). `warmup`: the epoch began with
/// random actions (D-SAC's train.learning_starts), so its steps/s is not the learner's.
pub fn progress_line(
    r: &psac::train::metrics::EpochRow,
    budget: u64,
    warmup: bool,
    eta_s: Option<f64>,
) -> String {
    let mut msg = format!(
        "epoch {}{}  env steps {}/{}  success {}  collision {}  AvgEpRet {}  {:.0} steps/s  {:.1} updates/s  ETA {}",
        r.epoch,
        if warmup { " (warm-up: random actions)" } else { "" },
        r.env_steps,
        budget,
        pct(r.success_rate),
        pct(r.collision_rate),
        r.avg_ep_ret.map_or("-".to_string(), |v| format!("{v:.1}")),
        r.env_steps_per_s,
        r.updates_per_s,
        eta_s.map_or("-".to_string(), duration)
    );
    if let (Some(s), Some(ret)) = (r.eval_success_rate, r.eval_return) {
        msg += &format!("  eval success {}  eval return {ret:.1}", pct(Some(s)));
    }
    msg
}

/// The progress bar's message (the bar shows the env steps): epoch, training success and
/// collision, AverageEpRet, ETA (none before it can be estimated); at most
/// [`super::BAR_MESSAGE`] characters.
pub fn bar_line(r: &psac::train::metrics::EpochRow, eta_s: Option<f64>) -> String {
    let ret = r.avg_ep_ret.map_or("-".to_string(), |v| {
        if v.abs() < 1000.0 {
            format!("{v:.1}")
        } else {
            format!("{v:.0}")
        }
    });
    let eta = eta_s.map_or(String::new(), |s| format!(" ETA {}", duration(s)));
    let line = format!(
        "ep {} ok {} hit {} ret {ret}{eta}",
        r.epoch,
        pct(r.success_rate),
        pct(r.collision_rate)
    );
    line.chars().take(super::BAR_MESSAGE).collect()
}

/// A rate as a whole percentage (`-` without one).
fn pct(x: Option<f64>) -> String {
    x.map_or("-".to_string(), |v| format!("{:.0}%", 100.0 * v))
}

/// Seconds as `1h02m03s`, `2m05s` or `7s`.
fn duration(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    match (s / 3600, s % 3600 / 60, s % 60) {
        (0, 0, sec) => format!("{sec}s"),
        (0, m, sec) => format!("{m}m{sec:02}s"),
        (h, m, sec) => format!("{h}h{m:02}m{sec:02}s"),
    }
}

/// The first free `base-N` (N = 1, 2, ...), created here so that two runs started at once
/// never share it; `field` is the setting errors name.
fn numbered_dir(base: &Path, field: &str) -> Result<PathBuf, Error> {
    let name = base
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .ok_or_else(|| {
            Error::from(InputError::new(
                field,
                base.display(),
                "must end in a directory name",
            ))
        })?;
    let parent = base.parent().unwrap_or(Path::new(""));
    if !parent.as_os_str().is_empty() {
        std::fs::create_dir_all(parent)
            .map_err(|e| InputError::about(field, format!("{}: {e}", parent.display())))?;
    }
    for n in 1u64.. {
        let dir = parent.join(format!("{name}-{n}"));
        match std::fs::create_dir(&dir) {
            Ok(()) => return Ok(dir),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => {
                return Err(InputError::about(
                    field,
                    format!("cannot create {}: {e}", dir.display()),
                )
                .into())
            }
        }
    }
    unreachable!("some N is free")
}

/// The figures' name for a run's policy: its method.
fn method_label(algo: psac::train::Algo) -> &'static str {
    match algo {
        psac::train::Algo::Dsac => "D-SAC policy",
        psac::train::Algo::Psac => "P-SAC policy",
    }
}

/// What an evaluation of `config`'s scenarios repeats: on one fixed scenario from its exact
/// start the deterministic policy plays the same episode every time, and the count says so.
fn same_episode_note(config: &psac::config::Config) -> &'static str {
    let fixed = config.scenario.distribution == psac::config::Distribution::Fixed;
    if fixed && config.env.start_noise == 0.0 {
        "; the fixed scenario from its exact start, so every episode is the same one \
         (--set env.start_noise=0.05 varies the start)"
    } else {
        ""
    }
}

/// `psac export`: writes the actor of the run in `checkpoint` (member 0) to `out`.
pub fn export(checkpoint: PathBuf, out: PathBuf) -> Result<(), Error> {
    psac::train::lock::refuse_run_file("--out", &out)?;
    let (_, sac) = psac::train::eval::load_policy(&checkpoint, &[])?;
    psac::train::policy::export(&sac, &out).map_err(Error::failed)?;
    println!(
        "wrote {} (the actor of {})",
        out.display(),
        checkpoint.display()
    );
    Ok(())
}

/// `psac plot DIR`: draws the run's learning curves to DIR/learning_curves.png.
pub fn plot(dir: PathBuf, preset: psac::plot::Preset) -> Result<(), Error> {
    // The run's metrics are the input: missing, malformed or empty is exit 2, as for `psac
    // sweep score`; failing to write the figure is exit 1.
    let rows =
        psac::train::metrics::plot_rows(&dir).map_err(|e| InputError::about("psac plot", e))?;
    let png = psac::train::metrics::plot_run(&dir, &rows, preset).map_err(Error::failed)?;
    println!("wrote {}", png.display());
    Ok(())
}

mod evaluation;
#[cfg(test)]
mod tests;

pub use evaluation::{eval, EvalFlags};
