//! `psac train`: online SAC on the vectorised environment, top to bottom.
//!
//! Per vector step: the policy acts on every instance (uniform random actions until
//! `train.learning_starts` env steps), the environment steps, the transitions go into the
//! replay ring, and `train.updates_per_step` gradient steps follow. Per epoch
//! (`run.epoch_env_steps`): one metrics row, and every `train.checkpoint_every` epochs (and at
//! the end) a checkpoint. All randomness of an epoch comes from the device's generator seeded
//! by (run.seed, epoch), so a run resumed from a checkpoint continues as if never stopped.

pub mod checkpoint;
mod epoch;
mod error;
pub mod eval;
pub mod lock;
pub mod metrics;
pub mod policy;
pub mod tensorboard;
pub mod threads;

pub use error::{stop_asked, stop_on_signals, TrainError, STOP};
pub use lock::claim_run_dir;

use crate::env::tensor::{EpisodeStats, TensorEnv};
use crate::env::Rows;
use crate::error::InputError;
use crate::gpu::device::Backend;
use crate::run::Run;
use crate::sac::replay::Replay;
use crate::sac::{Batch, Member, Sac, ACT};
use burn::tensor::{Device, Distribution, Tensor};
use checkpoint::{Counters, Stopped};
use metrics::{EpochRow, MetricsLog, NonFinite, StatsAccum};
use std::path::{Path, PathBuf};
use std::time::Instant;

pub use crate::config::Algo;

/// The seed of epoch `epoch`'s random stream.
pub fn epoch_seed(seed: u64, epoch: u64) -> u64 {
    let mut x = seed ^ epoch.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0xD1B5_4A32_D192_ED03;
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// What a finished run reports.
#[derive(Debug, Clone, serde::Serialize)]
pub struct TrainSummary {
    /// The run directory.
    pub dir: PathBuf,
    /// Where it ran.
    pub backend: String,
    /// Final counters.
    pub counters: Counters,
    /// The last epoch's row.
    pub last: Option<EpochRow>,
}

/// P-SAC's hook: fills the buffer and pre-trains before the online loop (fresh runs only).
pub trait PrefillFn {
    /// Fills `replay` and pre-trains `sac`; `dir` is the run directory (for its outputs).
    fn fill(&mut self, sac: &mut Sac, replay: &mut Replay, dir: &Path) -> Result<(), TrainError>;
}

/// A borrowed [`PrefillFn`].
pub type Prefill<'p> = &'p mut dyn PrefillFn;

/// Everything a training run holds.
pub struct Trainer<'e> {
    /// The resolved run (its config saved as `DIR/config.toml`; its problem the scenarios
    /// the env plays and the evaluation uses).
    pub run: Run,
    /// The run directory.
    pub dir: PathBuf,
    /// The learners.
    pub sac: Sac,
    /// Their replay rings.
    pub replay: Replay,
    /// The environment.
    pub env: Box<dyn TensorEnv + 'e>,
    /// Progress.
    pub counters: Counters,
    /// Per member: `Some` once its loss went non-finite and it was stopped (the others go on).
    pub stopped: Vec<Option<Stopped>>,
    /// Where it runs, for provenance: "cpu" or the adapter's name.
    pub adapter: String,
    device: Device,
    log: MetricsLog,
    /// Per member: the best evaluation so far (success rate, mean return), if any.
    best: Vec<Option<(f64, f64)>>,
    /// The run directory's lock, held as long as the trainer lives.
    _lock: lock::RunLock,
}

/// Whether evaluation `x` (success rate, mean return) beats `best`.
fn better(x: (f64, f64), best: Option<(f64, f64)>) -> bool {
    best.is_none_or(|b| x.0 > b.0 || (x.0 == b.0 && x.1 > b.1))
}

/// Builds the environment of `members` learners for `backend`.
pub fn make_env<'e>(
    run: &Run,
    backend: &'e Backend,
    device: &Device,
    members: usize,
) -> Result<Box<dyn TensorEnv + 'e>, TrainError> {
    let config = &run.config;
    let env = crate::env::open_learner(
        run.env.for_members(members),
        config.env.cpu_engine,
        backend,
        device,
    )?;
    if config.train.algo == Algo::Psac && config.psac.demo_reset > 0.0 && !env.takes_given_starts()
    {
        return Err(InputError::new(
            "psac.demo_reset",
            config.psac.demo_reset,
            "restarts from D1 states need the CPU env (--device cpu), the device env starts \
             every episode at the start",
        )
        .into());
    }
    Ok(env)
}

fn io_err(path: &Path) -> impl Fn(std::io::Error) -> TrainError + '_ {
    move |e| TrainError::Io(format!("{}: {e}", path.display()))
}

/// An I/O error whose message names its file already: a file psac refused (a FIFO or
/// directory where it belongs, one too large) is bad input (exit 2), anything else a failure.
fn file_err(e: std::io::Error) -> TrainError {
    if e.kind() == std::io::ErrorKind::InvalidInput {
        TrainError::Input(InputError::about("a run file", e.to_string()))
    } else {
        TrainError::Io(e.to_string())
    }
}

/// The replay buffer of `k` members for the config's budget and a pre-fill of
/// `prefill_rows`: on a device every replay column tensor is one storage binding, so the
/// members are kept in parts that fit one, and a run whose single member does not fit is
/// refused.
fn new_replay(
    run: &Run,
    backend: &Backend,
    device: &Device,
    k: usize,
    prefill_rows: usize,
) -> Result<Replay, TrainError> {
    let config = &run.config;
    let capacity = run.replay_capacity(prefill_rows);
    if prefill_rows > 0 && capacity < prefill_rows + config.env.num_envs {
        return Err(InputError::new(
            "sac.buffer_size",
            config.sac.buffer_size,
            format!(
                "P-SAC's pre-fill has {prefill_rows} rows (D1 and random transitions) and \
                 online learning needs room for env.num_envs = {} more; use at least {}",
                config.env.num_envs,
                prefill_rows + config.env.num_envs
            ),
        )
        .into());
    }
    Ok(match backend.max_binding() {
        Some(max_binding) => Replay::within_binding(
            k,
            capacity,
            config.env.observation.width(),
            device,
            max_binding,
        )
        .map_err(|m| {
            InputError::about(
                "sac.buffer_size (and run.env_steps)",
                format!(
                    "{m} on this adapter ({}); the run needs {} of memory in all ({k} \
                         member(s), {} of it the replay buffer): lower sac.buffer_size or \
                         run.env_steps",
                    backend.describe(),
                    crate::config::format_bytes(config.memory_estimate_for(k).total()),
                    crate::config::format_bytes(config.memory_estimate_for(k).replay),
                ),
            )
        })?,
        None => Replay::new(k, capacity, config.env.observation.width(), device),
    })
}

/// The run's state from its checkpoint `ckpt`: the learner, the replay ring (grown for an
/// extended budget), the env's episodes; its counters and stopped members.
fn resume_from(
    ckpt: &Path,
    run: &Run,
    sac: &mut Sac,
    replay: &mut Replay,
    env: &mut dyn TensorEnv,
    device: &Device,
) -> Result<(Counters, Vec<Option<Stopped>>), TrainError> {
    let (k, config) = (sac.k, &run.config);
    let grow = checkpoint::Grow {
        env_steps: config.run.env_steps as u64,
        buffer_size: config.sac.buffer_size,
        num_envs: config.env.num_envs,
    };
    let r = checkpoint::load(ckpt, sac, Some(replay), Some(grow), device)?;
    if r.replay_capacity != r.saved_replay_capacity {
        eprintln!(
            "the replay ring grows from {} to {} rows for the run's budget of {} env steps",
            r.saved_replay_capacity, r.replay_capacity, config.run.env_steps
        );
    } else if r.replay_capacity < run.replay_capacity(0) {
        eprintln!(
            "the replay ring stays at {} rows (it is full: the oldest rows are replaced, \
             as sac.buffer_size would do)",
            r.replay_capacity
        );
    }
    env.restore_state(&r.env)?;
    let stopped = if r.stopped.len() == k {
        r.stopped
    } else {
        vec![None; k]
    };
    sac.stop_members(&stopped.iter().map(Option::is_none).collect::<Vec<_>>());
    Ok((r.counters, stopped))
}

impl<'e> Trainer<'e> {
    /// A fresh run of the run's single learner in `run.out_dir` (which must not hold a
    /// checkpoint already), or the continuation of the one there (`resume`).
    pub fn open(
        run: Run,
        backend: &'e Backend,
        resume: bool,
        prefill: Option<(usize, Prefill<'_>)>,
    ) -> Result<Trainer<'e>, TrainError> {
        let members = vec![run.member.clone()];
        Trainer::open_members(run, members, backend, resume, prefill)
    }

    /// As [`Trainer::open`] for K = `members.len()` learners trained together in the same
    /// dispatches: each has its own hyperparameters, its own `env.num_envs` instances, its own
    /// region of the replay buffer and its own metrics rows (column `member`). Everything else
    /// (architecture, minibatch, env and reward constants, budget) is the config's.
    pub fn open_members(
        run: Run,
        members: Vec<Member>,
        backend: &'e Backend,
        resume: bool,
        prefill: Option<(usize, Prefill<'_>)>,
    ) -> Result<Trainer<'e>, TrainError> {
        if members.is_empty() {
            return Err(InputError::about("members", "a training run needs at least one").into());
        }
        let config = &run.config;
        let dir = config.run.out_dir.clone();
        let run_lock = claim_run_dir(&dir, resume)?;
        let ckpt = dir.join("checkpoint.bin");
        let device = backend.burn_device().map_err(TrainError::Device)?;
        let k = members.len();
        let prefill_rows = prefill.as_ref().map_or(0, |p| p.0);
        let mut replay = new_replay(&run, backend, &device, k, prefill_rows)?;
        let mut sac = Sac::new(run.shape.clone(), members, &device);
        let mut env = make_env(&run, backend, &device, k)?;
        let adapter = backend.describe();
        let mut counters = Counters::default();
        let mut stopped = vec![None; k];
        if resume {
            (counters, stopped) =
                resume_from(&ckpt, &run, &mut sac, &mut replay, &mut *env, &device)?;
        } else {
            let text = crate::files::provenance::Provenance::here(&adapter).toml_comment()
                + &config.to_toml();
            metrics::write_atomic(&dir.join("config.toml"), text.as_bytes())
                .map_err(io_err(&dir))?;
            if let Some((_, p)) = prefill {
                p.fill(&mut sac, &mut replay, &dir)?;
            }
        }
        // Which build, machine and adapter ran this session of the run (appended per resume).
        crate::files::provenance::record_session(&dir, &adapter).map_err(io_err(&dir))?;
        let (log, rows) = MetricsLog::open(&dir, counters.epoch, k).map_err(file_err)?;
        // One row per finished episode, where the env reports them one by one (the CPU env).
        if env.take_episodes().is_some() {
            metrics::open_episodes(&dir, counters.env_steps).map_err(file_err)?;
        }
        // The best evaluation so far comes back from the rows kept (a resumed run).
        let best = (0..k)
            .map(|m| {
                rows.iter()
                    .filter(|r| r.member == m)
                    .filter_map(|r| Some((r.eval_success_rate?, r.eval_return?)))
                    .fold(None, |b, x| if better(x, b) { Some(x) } else { b })
            })
            .collect();
        Ok(Trainer {
            run,
            dir,
            sac,
            replay,
            env,
            counters,
            stopped,
            adapter,
            device,
            log,
            best,
            _lock: run_lock,
        })
    }

    /// Runs epochs until the budget (`run.env_steps`) is spent; `on_epoch` sees each row.
    pub fn run(&mut self, mut on_epoch: impl FnMut(&EpochRow)) -> Result<TrainSummary, TrainError> {
        let budget = self.run.config.run.env_steps as u64;
        let mut last = None;
        while self.counters.env_steps < budget {
            let rows = self.epoch()?;
            for r in &rows {
                on_epoch(r);
            }
            last = rows.into_iter().next();
            let done = self.counters.env_steps >= budget;
            let stop = stop_asked();
            let every = self.run.config.train.checkpoint_every as u64;
            if done || stop || self.counters.epoch.is_multiple_of(every) {
                self.checkpoint()?;
            }
            if stop && !done {
                return Err(TrainError::Interrupted {
                    epoch: self.counters.epoch,
                    dir: self.dir.display().to_string(),
                });
            }
        }
        Ok(TrainSummary {
            dir: self.dir.clone(),
            backend: self.env.backend(),
            counters: self.counters,
            last,
        })
    }

    /// Where member `m`'s best policy is kept: `DIR/best.safetensors` (one learner) or
    /// `DIR/best-member-M.safetensors`.
    pub fn best_policy_path(&self, m: usize) -> PathBuf {
        if self.sac.k == 1 {
            self.dir.join("best.safetensors")
        } else {
            self.dir.join(format!("best-member-{m}.safetensors"))
        }
    }

    /// `train.eval_every`: evaluates each row's member (deterministic policy,
    /// `train.eval_episodes` episodes on the CPU twin), fills the row's eval columns and keeps
    /// a member's policy in [`Trainer::best_policy_path`] when it beats its best so far (higher
    /// success rate, then higher mean return). Uses no training randomness.
    fn evaluate_rows(&mut self, rows: &mut [EpochRow]) -> Result<(), TrainError> {
        let episodes = self.run.config.train.eval_episodes;
        for r in rows {
            let m = r.member;
            let one = self.sac.select(m);
            let report = eval::evaluate(&self.run, &one, episodes)?;
            let score = (report.success_rate, report.mean_return);
            r.eval_success_rate = Some(score.0);
            r.eval_return = Some(score.1);
            if better(score, self.best[m]) {
                self.best[m] = Some(score);
                let path = self.best_policy_path(m);
                policy::export(&one, &path).map_err(TrainError::Io)?;
            }
        }
        Ok(())
    }

    /// Writes `DIR/checkpoint.bin` (with the resolved config inside it), then `DIR/config.toml`
    /// from the same config, so that an extended budget survives the next resume: a resume
    /// reads the config the checkpoint holds.
    pub fn checkpoint(&mut self) -> Result<(), TrainError> {
        let state = self.env.save_state();
        let toml = self.run.config.to_toml();
        checkpoint::save(
            &self.dir.join("checkpoint.bin"),
            &self.sac,
            &self.replay,
            &self.counters,
            &state,
            &self.stopped,
            &toml,
        )?;
        let path = self.dir.join("config.toml");
        let text = crate::files::provenance::Provenance::here(&self.adapter).toml_comment() + &toml;
        metrics::write_atomic(&path, text.as_bytes()).map_err(io_err(&path))?;
        Ok(())
    }

    /// Writes member `m` alone as a one-learner run's checkpoint in `dir` (its weights,
    /// optimiser state, replay region and env instances): `psac eval` and `psac train --resume`
    /// take it like any run's.
    pub fn member_checkpoint(&mut self, m: usize, dir: &Path) -> Result<(), TrainError> {
        let n = self.env.num_envs() / self.sac.k;
        let state = self.env.save_state().slice(m * n..(m + 1) * n);
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
        // The member's own resolved config (a sweep trial's config.toml), when there is one.
        let toml = std::fs::read_to_string(dir.join("config.toml")).unwrap_or_default();
        checkpoint::save(
            &dir.join("checkpoint.bin"),
            &self.sac.select(m),
            &self.replay.select(m),
            &self.counters,
            &state,
            &self.stopped[m..m + 1],
            &toml,
        )?;
        Ok(())
    }
}
