//! The arguments the command bodies take, shared or nested by the commands of
//! [`crate::app::cli`]: where the config comes from ([`ConfigArgs`]), where work runs
//! ([`Device`], and [`DeviceArgs`], the one declaration of `--device` /
//! `--adapter`, opened once by [`DeviceArgs::backend`]), the `psac sweep` stages
//! ([`SweepAction`]) and the parts of `psac bench` ([`BenchWhat`]). An adapter the user named
//! that matches none is bad input (`Error::from(DeviceError)`).

use crate::app::error::{Error, InputError};
use clap::{Args, Subcommand};
use psac::config::{Config, ConfigError};
use psac::gpu::device::{gpu_context, software_context, Backend};
use psac::gpu::{DeviceError, GpuContext};
use std::path::PathBuf;

/// Where work runs (`--device`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Device {
    /// A real GPU when there is one (or the adapter PSAC_ADAPTER / --adapter names), else the
    /// rayon CPU path.
    Auto,
    /// The CPU path (the float64 model for `model`, rayon float32 for `pso`).
    #[default]
    Cpu,
    /// The WGSL kernels on the adapter PSAC_ADAPTER (or --adapter) picks: a real GPU if there
    /// is one, else the software adapter.
    Gpu,
    /// The WGSL kernels on the software adapter (Mesa lavapipe).
    Software,
}

impl Device {
    /// Opens the backend `self` names; `adapter` (else `PSAC_ADAPTER`) names the adapter.
    pub fn open(self, adapter: Option<&str>) -> Result<Backend, DeviceError> {
        match self {
            Device::Cpu => Ok(Backend::Cpu),
            Device::Auto => Backend::auto(adapter),
            Device::Gpu => Backend::gpu(adapter),
            Device::Software => Backend::software(),
        }
    }
}

/// Where the configuration comes from; shared by every command.
#[derive(Debug, Args, Clone, Default)]
pub struct ConfigArgs {
    /// Config file (TOML). Without it, the built-in defaults (the same as configs/paper.toml).
    #[arg(long, short = 'c', value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Override any key: --set section.key=value (repeatable; arrays by index: robot.dh.2.a=2).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// CPU threads to use (`run.threads`; 0 = every core): e.g. $SLURM_CPUS_PER_TASK.
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
}

impl ConfigArgs {
    /// Loads and validates the config, and sizes the thread pool by its `run.threads`.
    pub fn load(&self) -> Result<Config, ConfigError> {
        let c = Config::load(self.config.as_deref(), &self.overrides())?;
        psac::train::threads::use_threads(&c);
        Ok(c)
    }

    /// `--set`'s overrides, then `--threads` as `run.threads`.
    pub fn overrides(&self) -> Vec<String> {
        let mut set = self.set.clone();
        set.extend(self.threads.map(|n| format!("run.threads={n}")));
        set
    }
}

/// `psac sweep` stages.
#[derive(Debug, Subcommand)]
pub enum SweepAction {
    /// Write DIR/manifest.json and one resolved config per trial (DIR/trials/NNNN/config.toml).
    Plan {
        /// The sweep file (TOML).
        #[arg(long, short = 'c', value_name = "SWEEP.toml")]
        config: PathBuf,
        /// The sweep directory.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Override any key of every trial: --set section.key=value (after the sweep file's
        /// own `set`; repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Run exactly one planned trial alone (resumes it; does nothing if it has finished).
    Run {
        /// The sweep directory (from `psac sweep plan`).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// The trial's index (0-based: SLURM_ARRAY_TASK_ID, JOB_COMPLETION_INDEX ...).
        #[arg(long, value_name = "I")]
        trial: usize,
        /// CPU threads for this trial (0 = every core; default its run.threads): e.g.
        /// $SLURM_CPUS_PER_TASK.
        #[arg(long, value_name = "N")]
        threads: Option<usize>,
        #[command(flatten)]
        device: DeviceArgs,
    },
    /// Merge the finished trials' results into DIR/sweep.csv and DIR/sweep.png.
    Collect {
        /// The sweep directory.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
    },
    /// Print one run directory's result (from its metrics): for Optuna's ask/tell loop.
    Score {
        /// A run directory (psac train --out, or a sweep's trials/NNNN).
        dir: PathBuf,
        /// Which figure to print: final_avg_ep_ret, final_success_rate or steps_to_90.
        #[arg(long, default_value = "final_avg_ep_ret")]
        metric: String,
        /// Print the whole result as JSON instead.
        #[arg(long)]
        json: bool,
    },
}

/// What `psac bench` measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BenchWhat {
    /// fk, clearance and sextic_fitness kernels vs the rayon float32 CPU path.
    Kernels,
    /// The device swarm vs its CPU twin on the same scenarios (--scenarios, pso.iterations).
    Pso,
    /// Env-steps/s at N = 1, 64, 1024, 16384, 65536 on the device and on the CPU twin.
    Env,
    /// SAC updates/s at the config's sizes for K = 1, 8, 32 members, on burn flex and on the
    /// adapter (`--quick`: K = 1, 8 and fewer repetitions).
    Sac,
}

/// Where work runs, `--device` and `--adapter`: the one declaration every command flattens.
#[derive(Debug, Args, Clone, Default)]
pub struct DeviceArgs {
    /// auto (a real GPU, else the CPU path), cpu, gpu (the WGSL kernels, and burn's wgpu
    /// backend for training, on the adapter) or software (the same on lavapipe). Default: auto;
    /// for `psac model`, cpu (the float64 model).
    #[arg(long, value_enum, value_name = "DEVICE")]
    pub device: Option<Device>,
    #[command(flatten)]
    pub adapter: AdapterArg,
}

/// Six joint angles given as the flag `flag` (comma-separated): exactly six, each finite.
pub fn joint_angles(flag: &str, q: &[f64]) -> Result<[f64; psac::model::JOINTS], InputError> {
    let q: [f64; psac::model::JOINTS] = q.try_into().map_err(|_| {
        let given: Vec<String> = q.iter().map(f64::to_string).collect();
        InputError::new(
            flag,
            given.join(","),
            format!(
                "must be 6 joint angles (rad), comma-separated; {} given",
                q.len()
            ),
        )
    })?;
    if let Some(i) = q.iter().position(|x| !x.is_finite()) {
        return Err(InputError::new(
            format!("{flag}[{i}]"),
            q[i],
            "must be a finite angle (rad)",
        ));
    }
    Ok(q)
}

/// `--adapter` alone, for `psac bench` (which measures the CPU and the adapter side by side,
/// so it has no `--device`); [`DeviceArgs`] flattens it.
#[derive(Debug, Args, Clone, Default)]
pub struct AdapterArg {
    /// Force an adapter: gpu, software, or part of its name (else PSAC_ADAPTER).
    #[arg(long, value_name = "ADAPTER")]
    pub adapter: Option<String>,
}

impl DeviceArgs {
    /// `--device`, else the command's default.
    pub fn device_or(&self, default: Device) -> Device {
        self.device.unwrap_or(default)
    }

    /// `--adapter`.
    pub fn adapter(&self) -> Option<&str> {
        self.adapter.adapter.as_deref()
    }
}

impl DeviceArgs {
    /// The backend of `--device` (else the command's `default`) and `--adapter`, opened once.
    pub fn backend(&self, default: Device) -> Result<Backend, Error> {
        Ok(self.device_or(default).open(self.adapter())?)
    }

    /// [`DeviceArgs::backend`] for runs of `configs` (one learner each): an opened device's
    /// driver maps address space of its own (the software adapter about 2 GB), which counts
    /// against an address-space limit (`ulimit -v`), so each config's memory is checked
    /// again once the device is open (exit 2 naming the largest part, instead of an abort
    /// later). On the CPU nothing new is mapped and the check repeats validation's.
    pub fn backend_for<'a>(
        &self,
        default: Device,
        configs: impl IntoIterator<Item = &'a psac::config::Config>,
    ) -> Result<Backend, Error> {
        let backend = self.backend(default)?;
        if backend.context().is_some() {
            for c in configs {
                c.check_memory_for(1)?;
            }
        }
        Ok(backend)
    }
}

/// The wgpu context for `device` (`gpu` or `software`; `adapter` beats `PSAC_ADAPTER`).
pub fn open_context(device: Device, adapter: Option<&str>) -> Result<GpuContext, Error> {
    Ok(match device {
        Device::Software => software_context()?,
        _ => gpu_context(adapter)?,
    })
}
