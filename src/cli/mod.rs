//! The `psac` command line: the commands ([`Command`]), their dispatch ([`run`]) and how a
//! failure maps to an exit code ([`CliError`]); the shared arguments are in `args`, the device
//! opening in `device`.

mod args;
mod device;

pub use args::{BenchWhat, ConfigArgs, Device, DeviceArgs, SweepAction};
pub(crate) use device::pso_backend;
pub use device::{auto_device, open_device};

use crate::config::{Config, ConfigError};
use crate::jsonl;
use crate::model::{self, JOINTS};
use clap::{Parser, Subcommand};
use std::path::{Path, PathBuf};

/// P-SAC motion planning engine.
#[derive(Debug, Parser)]
#[command(name = "psac", version, about, propagate_version = true)]
pub struct Cli {
    /// The command to run.
    #[command(subcommand)]
    pub command: Command,
}

/// The commands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Validate a config, print it resolved, and print per-link clearance at start and goal.
    Check {
        #[command(flatten)]
        config: ConfigArgs,
    },
    /// Print the 7 joint origins p_0..p_6 of one configuration.
    Fk {
        /// Joint angles q1,...,q6 (rad).
        #[arg(long, value_delimiter = ',', num_args = 1.., allow_negative_numbers = true)]
        q: Vec<f64>,
        #[command(flatten)]
        config: ConfigArgs,
    },
    /// JSON lines on stdin → one JSON line per input on stdout: the float64 model (`--device
    /// cpu`) or the WGSL kernels in one batched launch (`--device gpu`: fk, segdist, fitness,
    /// reward).
    Model {
        /// What to evaluate.
        #[arg(value_enum)]
        op: jsonl::Op,
        #[command(flatten)]
        device: DeviceArgs,
        #[command(flatten)]
        config: ConfigArgs,
    },
    /// Plan collision-free sextic trajectories with the particle swarm (a swarm per scenario).
    Pso {
        /// Number of scenarios (sets scenario.count).
        #[arg(long, value_name = "N")]
        scenarios: Option<usize>,
        /// Output directory (sets run.out_dir).
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        #[command(flatten)]
        device: DeviceArgs,
        #[command(flatten)]
        config: ConfigArgs,
    },
    /// Run a fixed policy in the vectorised environment and report how its episodes end.
    Rollout {
        /// random, straight (to the goal in joint space) or pso (replay the PSO plan).
        #[arg(long, value_enum, default_value_t = crate::rollout::Policy::Random)]
        policy: crate::rollout::Policy,
        /// Instances (sets env.num_envs).
        #[arg(long, value_name = "N")]
        envs: Option<usize>,
        /// Vector steps (default: env.max_episode_steps, one episode each).
        #[arg(long, value_name = "S")]
        steps: Option<usize>,
        #[command(flatten)]
        device: DeviceArgs,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        config: ConfigArgs,
    },
    /// Train SAC online on the vectorised environment (D-SAC), or P-SAC (PSO-guided).
    Train {
        /// dsac (SAC from scratch) or psac (PSO plans pre-fill the buffer, then pre-training);
        /// sets train.algo over --config and --set (without it, train.algo; a resumed run
        /// keeps its own).
        #[arg(long, value_enum)]
        algo: Option<crate::train::Algo>,
        /// Output directory, used as given (sets run.out_dir). Without it, a fresh numbered
        /// directory: run.out_dir-1, run.out_dir-2, ... (runs/psac-1 by default).
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Continue the run in DIR from its last checkpoint (its config.toml, plus any --set).
        #[arg(long, value_name = "DIR", conflicts_with_all = ["out", "config"])]
        resume: Option<PathBuf>,
        /// The run's seed (sets run.seed).
        #[arg(long, value_name = "N")]
        seed: Option<u64>,
        /// Env steps to train for (sets run.env_steps; on --resume, extends the budget).
        #[arg(long, value_name = "N")]
        env_steps: Option<u64>,
        #[command(flatten)]
        device: DeviceArgs,
        #[command(flatten)]
        config: ConfigArgs,
    },
    /// Evaluate a policy deterministically (mean action): a run's checkpoint (with its
    /// config.toml, plus any --set) or an exported policy file (on --config / --set).
    Eval {
        /// The run directory (holds config.toml and checkpoint.bin).
        #[arg(long, value_name = "DIR", required_unless_present = "policy", conflicts_with_all = ["policy", "config"])]
        checkpoint: Option<PathBuf>,
        /// A policy written by `psac export` (safetensors), evaluated with no checkpoint.
        #[arg(long, value_name = "FILE")]
        policy: Option<PathBuf>,
        /// Episodes (default train.eval_episodes).
        #[arg(long, value_name = "E")]
        episodes: Option<usize>,
        /// Where the outputs go (default DIR/eval, or FILE's directory/eval).
        #[arg(long, value_name = "OUT")]
        out: Option<PathBuf>,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        config: ConfigArgs,
    },
    /// Write a run's actor alone (member 0) as a safetensors policy file.
    Export {
        /// The run directory (holds config.toml and checkpoint.bin).
        #[arg(long, value_name = "DIR")]
        checkpoint: PathBuf,
        /// The policy file to write.
        #[arg(long, value_name = "FILE")]
        out: PathBuf,
    },
    /// PSO vs D-SAC vs P-SAC over several seeds on the same budget: DIR/report.md,
    /// DIR/compare.json and figures (an interrupted comparison resumes).
    Compare {
        /// Seeds per method (run.seed, run.seed + 1, ...).
        #[arg(long, default_value_t = 5)]
        seeds: usize,
        /// Output directory.
        #[arg(long, value_name = "DIR", default_value = "runs/compare")]
        out: PathBuf,
        /// Also evaluate every final policy on held-out scenarios drawn with this
        /// scenario.random.seed (for a randomised scenario distribution).
        #[arg(long, value_name = "SEED")]
        heldout_seed: Option<u64>,
        /// Another learning method: NAME=FILE, a config file laid over the --config (the same
        /// --set overrides after it), e.g. psac-paper=configs/psac-paper.toml (repeatable).
        #[arg(long = "method", value_name = "NAME=FILE")]
        methods: Vec<String>,
        /// Start noise (rad) of the noisy-start evaluation of every final policy (0 = none).
        #[arg(long, default_value_t = 0.05)]
        noise_eval: f64,
        /// Episodes per seed of the noisy-start evaluation.
        #[arg(long, default_value_t = 100)]
        noise_eval_episodes: usize,
        #[command(flatten)]
        device: DeviceArgs,
        #[command(flatten)]
        config: ConfigArgs,
    },
    /// Hyperparameter sweep of a sweep file (grid, random or list over any config key, and
    /// seeds), compatible trials trained as batched learners: DIR/sweep.csv, DIR/sweep.png
    /// (resumable). `plan` / `run --trial I` / `collect` split it over a cluster.
    #[command(args_conflicts_with_subcommands = true)]
    Sweep {
        /// plan, run, collect or score (none: the whole sweep on this machine).
        #[command(subcommand)]
        action: Option<SweepAction>,
        /// The sweep file (TOML).
        #[arg(long, short = 'c', value_name = "SWEEP.toml")]
        config: Option<PathBuf>,
        /// The sweep directory (default runs/sweep-<file stem>).
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        #[command(flatten)]
        device: DeviceArgs,
    },
    /// Draw a run's learning curves (DIR/metrics.jsonl) to DIR/learning_curves.png.
    Plot {
        /// The run directory.
        dir: PathBuf,
    },
    /// Measure throughput on this machine and adapter, beside the CPU baseline (without a
    /// part: the whole engine, kernels, env, batched learners and the training loop).
    Bench {
        /// One part only (default: all of them).
        #[arg(value_enum)]
        what: Option<BenchWhat>,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
        /// Fewer, smaller batch sizes (a smoke run).
        #[arg(long)]
        quick: bool,
        /// Adapter for the GPU figures (as PSAC_ADAPTER: auto, gpu, software or a name).
        #[arg(long, value_name = "ADAPTER")]
        adapter: Option<String>,
        /// Scenarios for `bench pso` (sets scenario.count).
        #[arg(long, value_name = "N")]
        scenarios: Option<usize>,
        /// With the learner: run the PyTorch peer (benches/peers/sac_torch.py) in the same
        /// invocation, same sizes and threads, at the config's batch and 256 (python from
        /// PSAC_PYTHON, else python3).
        #[arg(long)]
        peer: bool,
        #[command(flatten)]
        config: ConfigArgs,
    },
}

/// A progress bar on stderr (hidden when stderr is not a terminal).
fn progress_bar(len: u64, what: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(len);
    bar.set_style(
        indicatif::ProgressStyle::with_template(&format!(
            "{what} {{bar:30}} {{pos}}/{{len}} {{msg}} [{{elapsed}}, ETA {{eta}}]"
        ))
        .expect("valid template"),
    );
    bar
}

fn pso(
    config: &ConfigArgs,
    scenarios: Option<usize>,
    out: Option<PathBuf>,
    device: Device,
    adapter: Option<&str>,
) -> Result<(), CliError> {
    let mut args = config.clone();
    if let Some(n) = scenarios {
        args.set.push(format!("scenario.count={n}"));
    }
    if let Some(dir) = &out {
        args.set.push(format!(
            "run.out_dir={}",
            toml::Value::String(dir.display().to_string())
        ));
    }
    let config = args.load()?;
    let backend = pso_backend(device, adapter)?;
    let bar = progress_bar(config.pso.iterations as u64, "pso");
    let report = crate::planner::plan(&config, &backend, |p| {
        bar.set_position(p.iteration as u64);
        bar.set_message(format!(
            "best f {:.5}  feasible {:.1}%",
            p.best_f,
            100.0 * p.feasible_fraction
        ));
    })
    .map_err(CliError::Invalid)?;
    bar.finish_and_clear();
    let dir = &config.run.out_dir;
    crate::planner::write_outputs(dir, &config, &report)
        .map_err(|e| CliError::Failed(anyhow::anyhow!(e)))?;
    println!(
        "planned {} scenario(s) on {}: {} iterations, {} evaluations in {:.2} s ({:.3e} evaluations/s), {} rejected draws",
        report.scenarios, report.adapter, report.iterations, report.evaluations, report.wall_s, report.evaluations_per_s, report.rejections
    );
    println!(
        "{:>8}  {:>12}  {:>5}  {:>10}  {:>10}  {:>13}",
        "scenario", "f", "f_ob", "sum_dθ", "dL_cm", "clearance_cm"
    );
    for p in report.plans.iter().take(10) {
        println!(
            "{:>8}  {:>12.6}  {:>5}  {:>10.4}  {:>10.3}  {:>13.4}",
            p.scenario, p.f, p.f_ob, p.sum_dtheta, p.d_l, p.min_clearance
        );
    }
    if report.plans.len() > 10 {
        println!("     ...  ({} more in pso.json)", report.plans.len() - 10);
    }
    println!(
        "collision-free: {}/{}; wrote {}",
        report.collision_free,
        report.scenarios,
        dir.display()
    );
    Ok(())
}

/// A command's failure: invalid input (exit 2) or anything else (exit 1).
#[derive(Debug)]
pub enum CliError {
    /// Bad config, bad arguments: the user's to fix.
    Invalid(String),
    /// Everything else.
    Failed(anyhow::Error),
    /// Stopped by a signal after writing a checkpoint (exit code 130).
    Interrupted(String),
}

impl From<ConfigError> for CliError {
    /// Every config problem, an unreadable file included, is the user's input to fix.
    fn from(e: ConfigError) -> Self {
        CliError::Invalid(e.to_string())
    }
}

impl From<std::io::Error> for CliError {
    fn from(e: std::io::Error) -> Self {
        CliError::Failed(e.into())
    }
}

impl CliError {
    /// The process exit code for this error.
    pub fn exit_code(&self) -> i32 {
        match self {
            CliError::Invalid(_) => 2,
            CliError::Failed(_) => 1,
            CliError::Interrupted(_) => 130,
        }
    }
}

impl std::fmt::Display for CliError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CliError::Invalid(m) | CliError::Interrupted(m) => write!(f, "{m}"),
            CliError::Failed(e) => write!(f, "{e:#}"),
        }
    }
}

/// Runs a parsed command.
pub fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Command::Check { config } => check(&config.load()?),
        Command::Fk { q, config } => fk(&config.load()?, &q),
        Command::Model { op, device, config } => {
            let config = config.load()?;
            let stdin = std::io::stdin().lock();
            let stdout = std::io::BufWriter::new(std::io::stdout().lock());
            if device.device_or(Device::Cpu) == Device::Cpu {
                jsonl::run(op, &config, stdin, stdout)?;
            } else {
                if !op.has_kernel() {
                    return Err(CliError::Invalid(format!(
                        "`psac model {}` has no GPU kernel (kernels: fk, segdist, fitness, reward); use --device cpu",
                        op.name()
                    )));
                }
                let ctx = open_device(device.device_or(Device::Cpu), device.adapter())?;
                jsonl::run_gpu(op, &config, &ctx, stdin, stdout)?;
            }
            Ok(())
        }
        Command::Pso {
            scenarios,
            out,
            device,
            config,
        } => pso(
            &config,
            scenarios,
            out,
            device.device_or(Device::Auto),
            device.adapter(),
        ),
        Command::Rollout {
            policy,
            envs,
            steps,
            device,
            json,
            config,
        } => rollout(
            &config,
            policy,
            envs,
            steps,
            device.device_or(Device::Auto),
            device.adapter(),
            json,
        ),
        Command::Train {
            algo,
            out,
            resume,
            seed,
            env_steps,
            device,
            config,
        } => {
            let mut config = config;
            if let Some(s) = seed {
                config.set.push(format!("run.seed={s}"));
            }
            if let Some(n) = env_steps {
                config.set.push(format!("run.env_steps={n}"));
            }
            train(
                algo,
                &config,
                out,
                resume,
                device.device_or(Device::Auto),
                device.adapter(),
            )
        }
        Command::Eval {
            checkpoint,
            policy,
            episodes,
            out,
            json,
            config,
        } => eval(checkpoint, policy, &config, episodes, out, json),
        Command::Export { checkpoint, out } => {
            let (_, sac) = crate::train::eval::load_policy(&checkpoint, &[])?;
            crate::train::policy::export(&sac, &out).map_err(CliError::Invalid)?;
            println!(
                "wrote {} (the actor of {})",
                out.display(),
                checkpoint.display()
            );
            Ok(())
        }
        Command::Compare {
            seeds,
            out,
            heldout_seed,
            methods,
            noise_eval,
            noise_eval_episodes,
            device,
            config,
        } => {
            if seeds == 0 {
                return Err(CliError::Invalid("--seeds = 0: must be at least 1".into()));
            }
            if !(noise_eval.is_finite() && noise_eval >= 0.0) {
                return Err(CliError::Invalid(format!(
                    "--noise-eval = {noise_eval}: must be a finite number >= 0"
                )));
            }
            if noise_eval_episodes == 0 {
                return Err(CliError::Invalid(
                    "--noise-eval-episodes = 0: must be at least 1".into(),
                ));
            }
            let cfg = config.load()?;
            let mut list = vec![
                crate::compare::Method {
                    name: "dsac".into(),
                    label: "D-SAC".into(),
                    config: with_algo(&cfg, crate::train::Algo::Dsac),
                },
                crate::compare::Method {
                    name: "psac".into(),
                    label: "P-SAC".into(),
                    config: with_algo(&cfg, crate::train::Algo::Psac),
                },
            ];
            for m in &methods {
                let Some((name, file)) = m.split_once('=') else {
                    return Err(CliError::Invalid(format!(
                        "--method {m}: must be NAME=FILE (e.g. psac-paper=configs/psac-paper.toml)"
                    )));
                };
                let ok = !name.is_empty()
                    && name
                        .chars()
                        .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
                    && !["dsac", "psac", "pso"].contains(&name);
                if !ok || list.iter().any(|x| x.name == name) {
                    return Err(CliError::Invalid(format!(
                        "--method {m}: NAME must be new, not dsac/psac/pso, and only letters, digits, - and _"
                    )));
                }
                let text = match &config.config {
                    Some(base) => std::fs::read_to_string(base)?,
                    None => String::new(),
                };
                let overlay = std::fs::read_to_string(file).map_err(|e| {
                    CliError::Invalid(format!("--method {m}: cannot read {file}: {e}"))
                })?;
                // The method's file over the base file: its tables replace the base's keys.
                let merged =
                    crate::config::Config::from_toml_layers(&text, &overlay, file, &config.set)?;
                list.push(crate::compare::Method {
                    name: name.into(),
                    label: name.into(),
                    config: merged,
                });
            }
            let cfg = list[0].config.clone();
            if heldout_seed.is_some()
                && cfg.scenario.distribution != crate::config::Distribution::Random
            {
                return Err(CliError::Invalid(
                    "--heldout-seed needs scenario.distribution = \"random\" (a fixed scenario has no held-out set)".into(),
                ));
            }
            let devices = pso_backend(device.device_or(Device::Auto), device.adapter())?;
            crate::train::stop_on_signals();
            // The command as a user types it (psac, not the binary's path).
            let command = std::iter::once("psac".to_string())
                .chain(std::env::args().skip(1))
                .collect::<Vec<_>>()
                .join(" ");
            let report = crate::compare::compare(&crate::compare::CompareArgs {
                config: cfg,
                seeds,
                out: out.clone(),
                heldout_seed,
                methods: list,
                noise_eval,
                noise_eval_episodes,
                pso_backend: &devices,
                command,
                log: &|m| eprintln!("{m}"),
            })
            .map_err(|e| CliError::Failed(anyhow::anyhow!(e)))?;
            print!(
                "{}",
                std::fs::read_to_string(out.join("report.md"))?
                    .split("## Config")
                    .next()
                    .unwrap_or("")
            );
            let _ = report;
            Ok(())
        }
        Command::Plot { dir } => {
            let png = crate::train::metrics::plot_run(&dir).map_err(CliError::Invalid)?;
            println!("wrote {}", png.display());
            Ok(())
        }
        Command::Sweep {
            action,
            config,
            out,
            device,
        } => sweep(action, config, out, device),
        Command::Bench {
            what,
            json,
            quick,
            adapter,
            scenarios,
            peer,
            config,
        } => bench(
            what,
            json,
            quick,
            peer,
            adapter.as_deref(),
            scenarios,
            config,
        ),
    }
}

/// `psac bench [PART]`: loads the config, opens the adapter, measures and prints.
fn bench(
    what: Option<BenchWhat>,
    json: bool,
    quick: bool,
    peer: bool,
    adapter: Option<&str>,
    scenarios: Option<usize>,
    config: ConfigArgs,
) -> Result<(), CliError> {
    let mut args = config;
    if what == Some(BenchWhat::Pso) {
        args.set.push(format!(
            "scenario.count={}",
            scenarios.unwrap_or(if quick { 10 } else { 100 })
        ));
        if quick {
            args.set.push("pso.iterations=10".into());
        }
    }
    let config = args.load()?;
    if peer && !matches!(what, None | Some(BenchWhat::Sac)) {
        return Err(CliError::Invalid(
            "--peer compares the learner: use it with `psac bench` or `psac bench sac`".into(),
        ));
    }
    let ctx = open_device(Device::Gpu, adapter)?;
    // The CPU learner beside the PyTorch peer, at the config's batch and at 256.
    let run_peer = || {
        let mut batches = vec![config.sac.batch_size];
        if config.sac.batch_size != 256 {
            batches.push(256);
        }
        eprintln!("measuring the CPU learner beside the PyTorch peer ...");
        crate::bench::sac::bench_peer(&config, &batches, if quick { 30 } else { 100 })
    };
    // The peer first: once burn's wgpu device exists (the adapter's learner rows), cubecl's
    // device-server threads wake every 150 µs for the rest of the process, about a quarter
    // of a core on a 2-core machine, and the CPU learner's rounds would pay for it.
    let peer_report = peer.then(run_peer);
    match what {
        None => {
            eprintln!("measuring kernels, env, batched learners and the training loop ...");
            let mut report =
                crate::bench::bench_engine(&ctx, &config, quick).map_err(CliError::Invalid)?;
            report.sac.peer = peer_report;
            emit(json, &report, report.table());
        }
        Some(BenchWhat::Sac) => {
            let (ks, reps): (&[usize], usize) = if quick {
                (&[1, 8], 3)
            } else {
                (&[1, 8, 32], 7)
            };
            let mut report = crate::bench::bench_sac(&config, ks, Some(&ctx), reps)
                .map_err(CliError::Invalid)?;
            report.peer = peer_report;
            emit(json, &report, report.table());
        }
        Some(BenchWhat::Env) => {
            let sizes: &[usize] = if quick {
                &[64, 16_384]
            } else {
                &[1, 64, 1024, 16_384, 65_536]
            };
            let report =
                crate::bench::bench_env(&ctx, &config, sizes).map_err(CliError::Invalid)?;
            emit(json, &report, report.table());
        }
        Some(BenchWhat::Pso) => {
            let report = crate::bench::bench_pso(&ctx, &config).map_err(CliError::Invalid)?;
            emit(json, &report, report.table());
        }
        Some(BenchWhat::Kernels) => {
            let (configs, particles): (&[usize], &[usize]) = if quick {
                (&[1_000, 100_000], &[200, 20_000])
            } else {
                (
                    &[1_000, 10_000, 100_000, 1_000_000],
                    &[200, 2_000, 20_000, 200_000],
                )
            };
            let report = crate::bench::bench_kernels(&ctx, &config, configs, particles);
            emit(json, &report, report.table());
        }
    }
    Ok(())
}

fn check(config: &Config) -> Result<(), CliError> {
    println!("# resolved config");
    print!("{}", config.to_toml());
    println!();
    let robot = config.robot_model();
    let wires = config.wires();
    for (name, q) in [("start", config.start()), ("goal", config.goal())] {
        let c = model::link_clearance(
            &robot.joint_points(&q),
            &wires,
            config.robot.link_radius,
            config.scenario.safety_margin,
        );
        println!("# per-link clearance at {name} q = {q:?}");
        println!(
            "{:>4}  {:>12}  {:>12}  {:>12}  {:>6}",
            "link", "distance_cm", "threshold_cm", "margin_cm", "wire"
        );
        for i in 0..JOINTS {
            match c.nearest_wire[i] {
                Some(w) => {
                    let threshold =
                        config.robot.link_radius + wires[w].radius + config.scenario.safety_margin;
                    println!(
                        "{:>4}  {:>12.4}  {:>12.4}  {:>12.4}  {:>6}",
                        i + 1,
                        c.distance[i],
                        threshold,
                        c.margin[i],
                        w
                    );
                }
                None => println!(
                    "{:>4}  {:>12}  {:>12}  {:>12}  {:>6}",
                    i + 1,
                    "-",
                    "-",
                    "-",
                    "none"
                ),
            }
        }
        println!();
    }
    println!("ok: config is valid; start and goal are collision-free");
    Ok(())
}

fn fk(config: &Config, q: &[f64]) -> Result<(), CliError> {
    let q: [f64; JOINTS] = q.try_into().map_err(|_| {
        CliError::Invalid(format!(
            "--q has {} values: must be 6 joint angles (rad), comma-separated",
            q.len()
        ))
    })?;
    if let Some(i) = q.iter().position(|x| !x.is_finite()) {
        return Err(CliError::Invalid(format!(
            "--q[{i}] = {}: must be a finite angle (rad)",
            q[i]
        )));
    }
    println!(
        "{:>6}  {:>14}  {:>14}  {:>14}",
        "point", "x_cm", "y_cm", "z_cm"
    );
    for (i, p) in config.robot_model().joint_points(&q).iter().enumerate() {
        println!(
            "{:>6}  {:>14.6}  {:>14.6}  {:>14.6}",
            format!("p{i}"),
            p.x,
            p.y,
            p.z
        );
    }
    Ok(())
}

fn rollout(
    config: &ConfigArgs,
    policy: crate::rollout::Policy,
    envs: Option<usize>,
    steps: Option<usize>,
    device: Device,
    adapter: Option<&str>,
    json: bool,
) -> Result<(), CliError> {
    use crate::env::{cpu::CpuEnv, EnvSetup, VecEnv};
    use crate::planner::Backend;
    if steps == Some(0) {
        return Err(CliError::Invalid(
            "--steps = 0: a rollout needs at least 1 vector step".into(),
        ));
    }
    let mut args = config.clone();
    if let Some(n) = envs {
        args.set.push(format!("env.num_envs={n}"));
    }
    let config = args.load()?;
    let setup = EnvSetup::from_config(&config, config.env.num_envs).map_err(CliError::Invalid)?;
    let backend = pso_backend(device, adapter)?;
    let plans: Vec<Vec<[f64; JOINTS]>> = if policy == crate::rollout::Policy::Pso {
        let report = crate::planner::plan(&config, &backend, |_| {}).map_err(CliError::Invalid)?;
        report
            .plans
            .iter()
            .zip(&setup.scenarios)
            .map(|(p, s)| {
                crate::planner::waypoints(&config.fitness_params_for(s), &p.x, config.env.step_size)
            })
            .collect()
    } else {
        Vec::new()
    };
    let steps = steps.unwrap_or(config.env.max_episode_steps);
    let scenario_of = setup.scenario_of.clone();
    let mut env: Box<dyn VecEnv + '_> = match &backend {
        Backend::Cpu => Box::new(CpuEnv::new(setup)),
        Backend::Gpu(ctx) => {
            Box::new(crate::kernels::env::GpuEnv::new(ctx, setup).map_err(CliError::Invalid)?)
        }
    };
    let report = crate::rollout::rollout(
        env.as_mut(),
        policy,
        steps,
        config.env.step_size,
        config.run.seed,
        &plans,
        &scenario_of,
    );
    emit(json, &report, report.table());
    Ok(())
}

/// Prints a report as pretty JSON or as its text table.
fn emit(json: bool, report: &impl serde::Serialize, table: String) {
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(report).expect("plain data")
        );
    } else {
        print!("{table}");
    }
}

impl From<crate::train::TrainError> for CliError {
    fn from(e: crate::train::TrainError) -> Self {
        match e {
            crate::train::TrainError::Invalid(m) => CliError::Invalid(m),
            // A checkpoint that fails its checks is the user's file to fix or replace.
            crate::train::TrainError::Checkpoint(
                c @ crate::train::checkpoint::CheckpointError::Invalid { .. },
            ) => CliError::Invalid(c.to_string()),
            e @ crate::train::TrainError::Interrupted { .. } => {
                CliError::Interrupted(e.to_string())
            }
            other => CliError::Failed(anyhow::anyhow!(other)),
        }
    }
}

/// Loads the config of `psac train`: fresh (`--config`, `--set`, `--out`) or resumed
/// (`DIR/config.toml` plus `--set`).
fn train_config(
    config: &ConfigArgs,
    out: Option<PathBuf>,
    resume: Option<&PathBuf>,
) -> Result<Config, CliError> {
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
            let text = crate::train::checkpoint::saved_config(&ckpt)
                .map_err(|e| CliError::Invalid(e.to_string()))?;
            if !text.is_empty() {
                let c = Config::from_toml_str(&text, &ckpt.display().to_string(), &args.set)?;
                c.validate()?;
                return Ok(c);
            }
        }
        let saved = dir.join("config.toml");
        if !saved.is_file() {
            return Err(CliError::Invalid(format!(
                "--resume {}: no config.toml there (is it a psac train directory?)",
                dir.display()
            )));
        }
        args.config = Some(saved);
    }
    Ok(args.load()?)
}

/// `config` with train.algo = `algo`.
fn with_algo(config: &Config, algo: crate::train::Algo) -> Config {
    let mut c = config.clone();
    c.train.algo = algo;
    c
}

fn train(
    algo: Option<crate::train::Algo>,
    config: &ConfigArgs,
    out: Option<PathBuf>,
    resume: Option<PathBuf>,
    device: Device,
    adapter: Option<&str>,
) -> Result<(), CliError> {
    use crate::train::{Backend, Trainer};
    let mut args = config.clone();
    if let (None, Some(algo)) = (&resume, algo) {
        args.set.push(format!(
            "train.algo={}",
            toml::Value::String(match algo {
                crate::train::Algo::Dsac => "dsac".into(),
                crate::train::Algo::Psac => "psac".into(),
            })
        ));
    }
    let mut config = train_config(&args, out.clone(), resume.as_ref())?;
    if out.is_none() && resume.is_none() {
        config.run.out_dir = numbered_dir(&config.run.out_dir)?;
    }
    // The directory is ours before anything is planned or written (P-SAC's PSO included).
    let _lock = crate::train::claim_run_dir(&config.run.out_dir, resume.is_some())?;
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
    let devices = pso_backend(device, adapter)?;
    let backend = match &devices {
        crate::planner::Backend::Gpu(c) => Backend::Gpu(c),
        crate::planner::Backend::Cpu => Backend::Cpu,
    };
    // P-SAC's steps 1–2 (PSO plans → D1 → pre-training) run for a fresh run only.
    let mut prefill = match (algo, &resume) {
        (crate::train::Algo::Psac, None) => {
            eprintln!("P-SAC: planning with PSO ...");
            let p = crate::psac::Prefill::plan(&config, &devices).map_err(CliError::Invalid)?;
            eprintln!(
                "P-SAC: D1 has {} transitions from {} plan(s) ({} rejected); {} random transitions; {} pre-training steps",
                p.report().dataset, p.report().plans.len(), p.report().rejected_plans, p.report().random, config.psac.pretrain_steps
            );
            Some(p)
        }
        _ => None,
    };
    let mut trainer = Trainer::open(
        config.clone(),
        &backend,
        resume.is_some(),
        prefill
            .as_mut()
            .map(|p| (p.rows(), p as &mut dyn crate::train::PrefillFn)),
    )?;
    eprintln!(
        "training {} on {} -> {}",
        match algo {
            crate::train::Algo::Dsac => "D-SAC",
            crate::train::Algo::Psac => "P-SAC",
        },
        trainer.env.backend(),
        trainer.dir.display()
    );
    crate::train::stop_on_signals();
    let budget = config.run.env_steps as u64;
    let bar = progress_bar(budget, "train");
    bar.set_position(trainer.counters.env_steps);
    // On a terminal the bar; in a batch job (nohup, Slurm, Kubernetes) one line per epoch.
    let lines = !std::io::IsTerminal::is_terminal(&std::io::stderr());
    let started = std::time::Instant::now();
    let first = trainer.counters.env_steps;
    let warmup = match algo {
        crate::train::Algo::Dsac => config.train.learning_starts as u64,
        crate::train::Algo::Psac => 0,
    };
    let mut before = first;
    let summary = trainer.run(|r| {
        bar.set_position(r.env_steps);
        let msg = progress_line(r, budget, before < warmup, {
            let done = r.env_steps.saturating_sub(first) as f64;
            let left = budget.saturating_sub(r.env_steps) as f64;
            started.elapsed().as_secs_f64() * left / done.max(1.0)
        });
        before = r.env_steps;
        if lines {
            tracing::info!(target: "psac::progress", "{msg}");
        } else {
            bar.set_message(msg);
        }
    });
    bar.finish_and_clear();
    let summary = summary?;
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
    let report = crate::train::eval::evaluate(&config, &trainer.sac, episodes)?;
    let out = summary.dir.join("eval");
    crate::train::eval::write_eval(&out, &config, &report, "SAC policy")
        .map_err(|e| CliError::Failed(anyhow::anyhow!(e)))?;
    println!(
        "evaluated policy ({episodes} episodes, mean action): {}",
        eval_line(&report)
    );
    let mut files = vec![
        "config.toml",
        "metrics.csv",
        "metrics.jsonl",
        "checkpoint.bin",
    ];
    if algo == crate::train::Algo::Psac {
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

/// The per-epoch progress line: epoch, env steps, outcome rates, AverageEpRet, rates, ETA
/// (and the eval columns when the epoch was evaluated). `warmup`: the epoch began with
/// random actions (D-SAC's train.learning_starts), so its steps/s is not the learner's.
pub fn progress_line(
    r: &crate::train::metrics::EpochRow,
    budget: u64,
    warmup: bool,
    eta_s: f64,
) -> String {
    let pct = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{:.0}%", 100.0 * v));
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
        duration(eta_s)
    );
    if let (Some(s), Some(ret)) = (r.eval_success_rate, r.eval_return) {
        msg += &format!("  eval success {}  eval return {ret:.1}", pct(Some(s)));
    }
    msg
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
/// never share it.
fn numbered_dir(base: &Path) -> Result<PathBuf, CliError> {
    let name = base
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .ok_or_else(|| {
            CliError::Invalid(format!(
                "run.out_dir = {}: must end in a directory name",
                base.display()
            ))
        })?;
    let parent = base.parent().unwrap_or(Path::new(""));
    if !parent.as_os_str().is_empty() {
        std::fs::create_dir_all(parent)
            .map_err(|e| CliError::Invalid(format!("run.out_dir: {}: {e}", parent.display())))?;
    }
    for n in 1u64.. {
        let dir = parent.join(format!("{name}-{n}"));
        match std::fs::create_dir(&dir) {
            Ok(()) => return Ok(dir),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => {
                return Err(CliError::Invalid(format!(
                    "run.out_dir: cannot create {}: {e}",
                    dir.display()
                )))
            }
        }
    }
    unreachable!("some N is free")
}

/// One line of an evaluation's outcome: success, collision, out of range, time-out, steps.
fn eval_line(r: &crate::train::eval::EvalReport) -> String {
    let count = |o: &str| r.per_episode.iter().filter(|e| e.outcome == o).count();
    let ok: Vec<usize> = r
        .per_episode
        .iter()
        .filter(|e| e.outcome == "success")
        .map(|e| e.steps)
        .collect();
    let steps = if ok.is_empty() {
        "-".to_string()
    } else {
        format!("{:.1}", ok.iter().sum::<usize>() as f64 / ok.len() as f64)
    };
    format!(
        "success {}/{n}  collision {}/{n}  out of range {}/{n}  time-out {}/{n}  mean steps to the goal {steps}  mean return {:.2}",
        count("success"),
        count("collision"),
        count("out_of_range"),
        count("timeout"),
        r.mean_return,
        n = r.episodes
    )
}

fn eval(
    checkpoint: Option<PathBuf>,
    policy: Option<PathBuf>,
    args: &ConfigArgs,
    episodes: Option<usize>,
    out: Option<PathBuf>,
    json: bool,
) -> Result<(), CliError> {
    let (config, sac, dir) = match (checkpoint, policy) {
        (Some(dir), _) => {
            let (config, sac) = crate::train::eval::load_policy(&dir, &args.set)?;
            (config, sac, dir)
        }
        (None, Some(file)) => {
            let config = args.load()?;
            let sac = crate::train::policy::load(&file, &config)?;
            let dir = file
                .parent()
                .filter(|d| !d.as_os_str().is_empty())
                .map_or_else(|| PathBuf::from("."), PathBuf::from);
            (config, sac, dir)
        }
        (None, None) => {
            return Err(CliError::Invalid(
                "psac eval needs --checkpoint DIR or --policy FILE".into(),
            ))
        }
    };
    let episodes = episodes.unwrap_or(config.train.eval_episodes);
    if episodes == 0 {
        return Err(CliError::Invalid(
            "--episodes = 0: must be at least 1".into(),
        ));
    }
    let report = crate::train::eval::evaluate(&config, &sac, episodes)?;
    let out = out.unwrap_or_else(|| dir.join("eval"));
    crate::train::eval::write_eval(&out, &config, &report, "SAC policy")
        .map_err(|e| CliError::Failed(anyhow::anyhow!(e)))?;
    let text = format!(
        "{} episodes: success {:.1}%  collision {:.1}%  mean return {:.2}  path length {:.3} rad  jerk {:.3e}\n{}\nwrote {}\n",
        report.episodes,
        100.0 * report.success_rate,
        100.0 * report.collision_rate,
        report.mean_return,
        report.mean_path_length,
        report.mean_jerk,
        eval_line(&report),
        out.display()
    );
    emit(json, &report, text);
    Ok(())
}

/// An interrupted sweep stage says how to continue it (finished trials are kept, the run in
/// progress has its checkpoint).
fn resumable(e: crate::train::TrainError, again: &str) -> CliError {
    match e {
        crate::train::TrainError::Interrupted { .. } => CliError::Interrupted(format!(
            "interrupted; finished trials are kept and the run in progress is checkpointed: \
             continue with `{again}`"
        )),
        other => other.into(),
    }
}

fn sweep(
    action: Option<SweepAction>,
    config: Option<PathBuf>,
    out: Option<PathBuf>,
    device: DeviceArgs,
) -> Result<(), CliError> {
    use crate::sweep;
    let log = |m: &str| eprintln!("{m}");
    let devices = |d: &DeviceArgs| pso_backend(d.device_or(Device::Auto), d.adapter());
    fn train_backend(p: &crate::planner::Backend) -> crate::train::Backend<'_> {
        match p {
            crate::planner::Backend::Gpu(c) => crate::train::Backend::Gpu(c),
            crate::planner::Backend::Cpu => crate::train::Backend::Cpu,
        }
    }
    let table = |out: &std::path::Path, results: &[sweep::TrialResult]| {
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
    };
    match action {
        None => {
            let Some(file) = config else {
                return Err(CliError::Invalid(
                    "psac sweep needs --config SWEEP.toml (or one of plan, run, collect, score)"
                        .into(),
                ));
            };
            let out = out.unwrap_or_else(|| {
                PathBuf::from(format!(
                    "runs/sweep-{}",
                    file.file_stem()
                        .map_or("sweep".into(), |s| s.to_string_lossy())
                ))
            });
            let pso = devices(&device)?;
            crate::train::stop_on_signals();
            let d = sweep::Devices {
                train: train_backend(&pso),
                pso: &pso,
            };
            let results = sweep::sweep(&file, &out, &d, &log).map_err(|e| {
                resumable(
                    e,
                    &format!(
                        "psac sweep --config {} --out {}",
                        file.display(),
                        out.display()
                    ),
                )
            })?;
            table(&out, &results);
            Ok(())
        }
        Some(SweepAction::Plan { config, out }) => {
            let m = sweep::plan(&config, &out)?;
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
        Some(SweepAction::Run { out, trial, device }) => {
            let pso = devices(&device)?;
            crate::train::stop_on_signals();
            let d = sweep::Devices {
                train: train_backend(&pso),
                pso: &pso,
            };
            let r = sweep::run_trial(&out, trial, &d, &log).map_err(|e| {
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
        Some(SweepAction::Score { dir, metric, json }) => {
            let r = sweep::score(&dir)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&r).expect("plain data"));
                return Ok(());
            }
            let v = match metric.as_str() {
                "final_avg_ep_ret" => r.final_avg_ep_ret,
                "final_success_rate" => r.final_success_rate,
                "steps_to_90" => r.steps_to_90.map(|s| s as f64),
                other => {
                    return Err(CliError::Invalid(format!(
                    "--metric {other}: must be final_avg_ep_ret, final_success_rate or steps_to_90"
                )))
                }
            };
            match v {
                Some(v) => {
                    println!("{v}");
                    Ok(())
                }
                None => Err(CliError::Failed(anyhow::anyhow!(
                    "{}: {metric} is undefined (no episode ended, or the level was never reached)",
                    dir.display()
                ))),
            }
        }
    }
}
