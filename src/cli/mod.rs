//! The `psac` command line: the commands ([`Command`]), their dispatch to the bodies in
//! [`crate::app`] ([`run`]) and how a failure maps to an exit code ([`CliError`]). The
//! arguments the commands share are in `args` ([`ConfigArgs`], [`DeviceArgs`] ...), the device
//! opening in `device` ([`DeviceArgs::backend`], [`open_context`]).

mod args;
mod device;

pub use args::{BenchWhat, ConfigArgs, DeviceArgs, SweepAction};
pub use device::open_context;

use crate::app::{self, jsonl};
use crate::config::ConfigError;
use clap::{Parser, Subcommand};
use std::path::PathBuf;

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

/// Runs a parsed command.
pub fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Command::Check { config } => app::check::check(&config.load()?),
        Command::Fk { q, config } => app::check::fk(&config.load()?, &q),
        Command::Model { op, device, config } => app::check::model(op, &device, &config),
        Command::Pso {
            scenarios,
            out,
            device,
            config,
        } => app::pso::pso(&config, scenarios, out, &device),
        Command::Rollout {
            policy,
            envs,
            steps,
            device,
            json,
            config,
        } => app::pso::rollout(&config, policy, envs, steps, &device, json),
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
            app::train::train(algo, &config, out, resume, &device)
        }
        Command::Eval {
            checkpoint,
            policy,
            episodes,
            out,
            json,
            config,
        } => app::train::eval(checkpoint, policy, &config, episodes, out, json),
        Command::Export { checkpoint, out } => app::train::export(checkpoint, out),
        Command::Compare {
            seeds,
            out,
            heldout_seed,
            methods,
            noise_eval,
            noise_eval_episodes,
            device,
            config,
        } => app::compare::command::run(
            app::compare::command::CompareFlags {
                seeds,
                out,
                heldout_seed,
                methods,
                noise_eval,
                noise_eval_episodes,
            },
            &device,
            &config,
        ),
        Command::Plot { dir } => app::train::plot(dir),
        Command::Sweep {
            action,
            config,
            out,
            device,
        } => app::sweep::command::run(action, config, out, device),
        Command::Bench {
            what,
            json,
            quick,
            adapter,
            scenarios,
            peer,
            config,
        } => app::bench::command::run(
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
