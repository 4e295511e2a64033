//! The `psac` command line: the commands and their flags ([`Command`]) and their dispatch to
//! the bodies in [`crate::app`] ([`run`]); a failure is a [`crate::app::error::Error`], whose exit
//! code is decided in one place ([`crate::app::error::Error::exit_code`]). The arguments the
//! commands share ([`ConfigArgs`], [`DeviceArgs`] ...) are the bodies' own, in
//! [`crate::app::args`]: the command line sits above the application, never below it.

use crate::app::args::{AdapterArg, BenchWhat, ConfigArgs, DeviceArgs, SweepAction};
use crate::app::error::Error;
use crate::app::{self, jsonl};
use clap::{Parser, Subcommand};
use std::path::PathBuf;

/// P-SAC motion planning engine.
#[derive(Debug, Parser)]
#[command(
    name = "psac",
    version = psac::files::provenance::VERSION_LINE,
    about,
    propagate_version = true
)]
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
    /// cpu`) or the WGSL kernels in batched launches of up to 65 536 lines (`--device gpu`: fk,
    /// segdist, fitness, reward).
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
    /// Plan one scenario with the certified planner (or, with --serve, one per JSON line on
    /// stdin) and print the timed, certified joint path as JSON.
    Plan {
        #[command(flatten)]
        flags: app::plan::PlanFlags,
        #[command(flatten)]
        config: ConfigArgs,
    },
    /// Run a fixed policy in the vectorised environment and report how its episodes end.
    Rollout {
        /// random, straight (to the goal in joint space) or pso (replay the PSO plan).
        #[arg(long, value_enum, default_value_t = crate::app::rollout::Policy::Random)]
        policy: crate::app::rollout::Policy,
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
        /// Write every step (actions, observations, rewards, terminated, truncated) as NumPy
        /// .npy files into DIR, a new directory.
        #[arg(long, value_name = "DIR")]
        trace: Option<PathBuf>,
        #[command(flatten)]
        config: ConfigArgs,
    },
    /// Train P-SAC (PSO-guided SAC, the default) or SAC from scratch (D-SAC) on the vectorised
    /// environment.
    Train {
        /// psac (PSO plans pre-fill the buffer, then pre-training; the default) or dsac (SAC
        /// from scratch); sets train.algo over --config and --set (without it, train.algo; a
        /// resumed run keeps its own).
        #[arg(long, value_enum)]
        algo: Option<psac::train::Algo>,
        /// Output directory, used as given (sets run.out_dir). Without it, a fresh numbered
        /// directory: run.out_dir-1, run.out_dir-2, ... (runs/psac-1 by default).
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Continue the run in DIR from its last checkpoint (its config.toml, plus any --set).
        #[arg(long, value_name = "DIR", conflicts_with_all = ["out", "config"])]
        resume: Option<PathBuf>,
        /// Start afresh in an --out directory that holds an earlier run's files but no
        /// checkpoint to resume (they are removed first); without it such a directory is
        /// refused.
        #[arg(long, conflicts_with = "resume")]
        force: bool,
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
        #[command(flatten)]
        flags: app::train::EvalFlags,
        #[command(flatten)]
        heldout: app::heldout::HeldoutFlags,
        /// Where the swarm plans the held-out scenarios (with --pso); the policy runs on the
        /// CPU twin.
        #[command(flatten)]
        device: DeviceArgs,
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
        #[command(flatten)]
        flags: app::compare::command::CompareFlags,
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
        /// The sweep directory (default `runs/sweep-<file stem>`).
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Override any key of every trial: --set section.key=value (after the sweep file's
        /// own `set`; repeatable). A sweep directory remembers them: continue it with the same.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// CPU threads for this process (0 = every core; default the trials' run.threads):
        /// this machine's grant, not remembered by the sweep directory.
        #[arg(long, value_name = "N")]
        threads: Option<usize>,
        #[command(flatten)]
        device: DeviceArgs,
    },
    /// Draw a run's learning curves (DIR/metrics.jsonl) to DIR/learning_curves.png.
    Plot {
        /// The run directory.
        dir: PathBuf,
        /// The figure's sizes: screen, or paper (3.5 in panels at 300 dpi, text of 8 pt and
        /// more, two panels a row).
        #[arg(long, value_enum, default_value_t = psac::plot::Preset::Screen)]
        preset: psac::plot::Preset,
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
        /// The adapter of the GPU figures.
        #[command(flatten)]
        adapter: AdapterArg,
        /// Scenarios for `bench pso` (sets scenario.count).
        #[arg(long, value_name = "N")]
        scenarios: Option<usize>,
        /// Run the peers in the same invocation, same sizes and threads (python from
        /// PSAC_PYTHON, else python3): with the learner the PyTorch peer
        /// (benches/peers/sac_torch.py) at the config's batch and 256; with kernels, env or
        /// pso the JAX and numpy peers (benches/peers/kernels_jax.py, kernels_numpy.py).
        #[arg(long)]
        peer: bool,
        #[command(flatten)]
        config: ConfigArgs,
    },
}

/// Runs a parsed command.
pub fn run(cli: Cli) -> Result<(), Error> {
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
        Command::Plan { flags, config } => app::plan::plan(flags, &config),
        Command::Rollout {
            policy,
            envs,
            steps,
            device,
            json,
            trace,
            config,
        } => app::pso::rollout(
            &config,
            policy,
            envs,
            steps,
            &device,
            json,
            trace.as_deref(),
        ),
        Command::Train {
            algo,
            out,
            resume,
            force,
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
            app::train::train(algo, &config, out, resume, force, &device)
        }
        Command::Eval {
            flags,
            heldout,
            device,
            config,
        } => app::train::eval(flags, &heldout, &device, &config),
        Command::Export { checkpoint, out } => app::train::export(checkpoint, out),
        Command::Compare {
            flags,
            device,
            config,
        } => app::compare::command::run(flags, &device, &config),
        Command::Plot { dir, preset } => app::train::plot(dir, preset),
        Command::Sweep {
            action,
            config,
            out,
            set,
            threads,
            device,
        } => app::sweep::run(action, config, out, &set, threads, device),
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
            adapter.adapter.as_deref(),
            scenarios,
            config,
        ),
    }
}
