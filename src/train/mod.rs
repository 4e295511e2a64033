//! `psac train`: online SAC on the vectorised environment, top to bottom.
//!
//! Per vector step: the policy acts on every instance (uniform random actions until
//! `train.learning_starts` env steps), the environment steps, the transitions go into the
//! replay ring, and `train.updates_per_step` gradient steps follow. Per epoch
//! (`run.epoch_env_steps`): one metrics row, and every `train.checkpoint_every` epochs (and at
//! the end) a checkpoint. All randomness of an epoch comes from the device's generator seeded
//! by (run.seed, epoch), so a run resumed from a checkpoint continues as if never stopped.

pub mod checkpoint;
mod error;
pub mod eval;
pub mod lock;
pub mod metrics;
pub mod policy;
pub mod tensorboard;
pub mod threads;

pub use error::{stop_asked, stop_on_signals, TrainError, STOP};
pub use lock::claim_run_dir;

use crate::config::Config;
use crate::env::gpu::GpuEnv;
use crate::env::tensor::{EpisodeStats, HostEnv, TensorEnv};
use crate::env::Rows;
use crate::env::{cpu::CpuEnv, EnvSetup};
use crate::error::InputError;
use crate::gpu::device::Backend;
use crate::problem::Problem;
use crate::sac::config::{member, replay_capacity, sac_shape};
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
    /// The run's config (resolved, saved as `DIR/config.toml`).
    pub config: Config,
    /// Its problem (the scenarios the env plays and the evaluation uses).
    pub problem: Problem,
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

/// Builds the environment for `backend`.
pub fn make_env<'e>(
    config: &Config,
    problem: &Problem,
    backend: &'e Backend,
    device: &Device,
    members: usize,
) -> Result<Box<dyn TensorEnv + 'e>, TrainError> {
    let setup = EnvSetup::for_members(config, problem, config.env.num_envs, members);
    if matches!(backend, Backend::Gpu(_))
        && config.train.algo == Algo::Psac
        && config.psac.demo_reset > 0.0
    {
        return Err(InputError::new(
            "psac.demo_reset",
            config.psac.demo_reset,
            "restarts from D1 states need the CPU env (--device cpu), the device env starts \
             every episode at the start",
        )
        .into());
    }
    Ok(match backend {
        Backend::Cpu => match config.env.cpu_engine {
            crate::config::CpuEngine::F64 => Box::new(HostEnv::new(CpuEnv::new(setup), device)),
            crate::config::CpuEngine::Simd => {
                Box::new(HostEnv::new(crate::env::simd::SimdEnv::new(setup)?, device))
            }
        },
        Backend::Gpu(ctx) => Box::new(GpuEnv::with_learner(ctx, setup, device)?),
    })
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

impl<'e> Trainer<'e> {
    /// A fresh run of the config's single learner in `config.run.out_dir` (which must not hold
    /// a checkpoint already), or the continuation of the one there (`resume`).
    pub fn open(
        config: Config,
        problem: Problem,
        backend: &'e Backend,
        resume: bool,
        prefill: Option<(usize, Prefill<'_>)>,
    ) -> Result<Trainer<'e>, TrainError> {
        let members = vec![member(&config)];
        Trainer::open_members(config, problem, members, backend, resume, prefill)
    }

    /// As [`Trainer::open`] for K = `members.len()` learners trained together in the same
    /// dispatches: each has its own hyperparameters, its own `env.num_envs` instances, its own
    /// region of the replay buffer and its own metrics rows (column `member`). Everything else
    /// (architecture, minibatch, env and reward constants, budget) is the config's.
    pub fn open_members(
        config: Config,
        problem: Problem,
        members: Vec<Member>,
        backend: &'e Backend,
        resume: bool,
        prefill: Option<(usize, Prefill<'_>)>,
    ) -> Result<Trainer<'e>, TrainError> {
        if members.is_empty() {
            return Err(InputError::about("members", "a training run needs at least one").into());
        }
        let dir = config.run.out_dir.clone();
        let run_lock = claim_run_dir(&dir, resume)?;
        let ckpt = dir.join("checkpoint.bin");
        let device = backend.burn_device().map_err(TrainError::Device)?;
        let k = members.len();
        let prefill_rows = prefill.as_ref().map_or(0, |p| p.0);
        let capacity = replay_capacity(&config, prefill_rows);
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
        // On a device every replay column tensor is one storage binding: the members are kept
        // in parts that fit one, and a run whose single member does not fit is refused here.
        let mut replay = match backend {
            Backend::Gpu(ctx) => Replay::within_binding(
                k,
                capacity,
                config.env.observation.width(),
                &device,
                ctx.max_binding(),
            )
            .map_err(|m| {
                InputError::about(
                    "sac.buffer_size (and run.env_steps)",
                    format!(
                        "{m} on this adapter ({}); the run needs {} of memory in all ({k} \
                             member(s), {} of it the replay buffer): lower sac.buffer_size or \
                             run.env_steps",
                        ctx.summary.name,
                        crate::config::format_bytes(config.memory_estimate_for(k).total()),
                        crate::config::format_bytes(config.memory_estimate_for(k).replay),
                    ),
                )
            })?,
            Backend::Cpu => Replay::new(k, capacity, config.env.observation.width(), &device),
        };
        let mut sac = Sac::new(sac_shape(&config), members, &device);
        let mut env = make_env(&config, &problem, backend, &device, k)?;
        let adapter = backend.describe();
        let mut counters = Counters::default();
        let mut stopped = vec![None; k];
        if resume {
            let grow = checkpoint::Grow {
                env_steps: config.run.env_steps as u64,
                buffer_size: config.sac.buffer_size,
                num_envs: config.env.num_envs,
            };
            let r = checkpoint::load(&ckpt, &mut sac, Some(&mut replay), Some(grow), &device)?;
            if r.replay_capacity != r.saved_replay_capacity {
                eprintln!(
                    "the replay ring grows from {} to {} rows for the run's budget of {} env steps",
                    r.saved_replay_capacity, r.replay_capacity, config.run.env_steps
                );
            } else if r.replay_capacity < replay_capacity(&config, 0) {
                eprintln!(
                    "the replay ring stays at {} rows (it is full: the oldest rows are replaced, \
                     as sac.buffer_size would do)",
                    r.replay_capacity
                );
            }
            env.restore_state(&r.env)?;
            counters = r.counters;
            if r.stopped.len() == k {
                stopped = r.stopped;
            }
            sac.stop_members(&stopped.iter().map(Option::is_none).collect::<Vec<_>>());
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
            config,
            problem,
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
        let budget = self.config.run.env_steps as u64;
        let mut last = None;
        while self.counters.env_steps < budget {
            let rows = self.epoch()?;
            for r in &rows {
                on_epoch(r);
            }
            last = rows.into_iter().next();
            let done = self.counters.env_steps >= budget;
            let stop = stop_asked();
            let every = self.config.train.checkpoint_every as u64;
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
        let episodes = self.config.train.eval_episodes;
        for r in rows {
            let m = r.member;
            let one = self.sac.select(m);
            let report = eval::evaluate(&self.config, &self.problem, &one, episodes)?;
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
        let toml = self.config.to_toml();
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

    /// One epoch: vector steps until `run.epoch_env_steps` more env steps per member (or the
    /// budget). Returns one row per member still running; a member whose statistics went
    /// non-finite is stopped (recorded in [`Trainer::stopped`]) and the others go on. When no
    /// member is left the run fails with [`TrainError::NonFinite`].
    pub fn epoch(&mut self) -> Result<Vec<EpochRow>, TrainError> {
        let start = Instant::now();
        let (steps0, updates0) = (self.counters.env_steps, self.counters.updates);
        let stats = self.act_and_learn()?;
        // The epoch's statistics: one read-back.
        let wall = start.elapsed().as_secs_f64();
        self.counters.wall_s += wall;
        self.counters.epoch += 1;
        let episodes = self.close_episodes()?;
        let (means, bad) = stats.finish();
        self.stop_non_finite(&bad)?;
        let k = self.sac.k;
        let steps = self.counters.env_steps - steps0;
        let updates = self.counters.updates - updates0;
        let mut rows: Vec<EpochRow> = (0..k)
            .filter(|&m| self.stopped[m].is_none())
            .map(|m| {
                EpochRow::new(
                    m,
                    &self.counters,
                    &episodes[m],
                    means.as_ref().map(|v| v[m]),
                    updates,
                    steps,
                    wall,
                )
            })
            .collect();
        self.counters.episodes += episodes.iter().map(|e| e.episodes).sum::<u64>();
        let every = self.config.train.eval_every as u64;
        let end = self.counters.env_steps >= self.config.run.env_steps as u64;
        if every > 0 && (end || self.counters.env_steps / every > steps0 / every) {
            self.evaluate_rows(&mut rows)?;
        }
        for r in &rows {
            self.log.append(r).map_err(file_err)?;
        }
        Ok(rows)
    }

    /// The epoch's env steps: act (uniform random actions while warming up, then a sample of
    /// π), step, store, restart from D1 states (P-SAC), learn; the updates' statistics.
    fn act_and_learn(&mut self) -> Result<StatsAccum, TrainError> {
        let c = &self.config;
        let (k, batch) = (self.sac.k, c.sac.batch_size);
        let n = self.env.num_envs() / k;
        let epoch = self.counters.epoch;
        let target =
            (self.counters.env_steps + c.run.epoch_env_steps as u64).min(c.run.env_steps as u64);
        // P-SAC's buffer starts filled (D1 and random transitions): no random warm-up.
        let learning_starts = match c.train.algo {
            Algo::Dsac => c.train.learning_starts as u64,
            Algo::Psac => 0,
        };
        let updates_per_step = c.train.updates_per_step;
        crate::sac::draw::reseed(&self.device, epoch_seed(c.run.seed, epoch));
        let mut stats = StatsAccum::new(k, &self.device);
        let w = self.env.obs_width();
        let mut obs = self.env.observations().reshape([k, n, w]);
        // Stopped members hold still (their weights may be non-finite).
        let dead: Vec<bool> = self.stopped.iter().map(Option::is_some).collect();
        let hold = dead.iter().any(|&d| d).then(|| {
            let flags: Vec<bool> = dead.iter().flat_map(|&d| vec![d; n * ACT]).collect();
            Tensor::<3, burn::tensor::Bool>::from_data(
                burn::tensor::TensorData::new(flags, [k, n, ACT]),
                &self.device,
            )
        });
        // P-SAC's restarts from D1 states (the protected rows' observations, member 0's).
        let demo_states: Rows<f32> =
            if c.train.algo == Algo::Psac && c.psac.demo_reset > 0.0 && self.replay.protected > 0 {
                let p = self.replay.protected;
                let v: Vec<f32> = self
                    .replay
                    .rows(0..1, 0..p)
                    .obs
                    .into_data()
                    .try_into_vec()
                    .expect("float32");
                Rows::from_flat(w, v)
            } else {
                Rows::new(w)
            };
        let mut reset_rng = {
            use rand::SeedableRng;
            rand_chacha::ChaCha8Rng::seed_from_u64(epoch_seed(c.run.seed, epoch) ^ 0xD1_5E7)
        };
        while self.counters.env_steps < target {
            // Act: uniform random actions while warming up, then a sample of π.
            let mut action = if self.counters.env_steps < learning_starts {
                crate::sac::draw::random(
                    [k, n, ACT],
                    Distribution::Uniform(-1.0, 1.0),
                    &self.device,
                )
            } else {
                let eps = crate::sac::draw::random(
                    [k, n, ACT],
                    Distribution::Normal(0.0, 1.0),
                    &self.device,
                );
                self.sac.act(obs.clone(), Some(eps))
            };
            if let Some(h) = &hold {
                action = action.mask_fill(h.clone(), 0.0);
            }
            let step = self.env.step(action.clone().reshape([k * n, ACT]));
            self.replay.insert(&Batch {
                obs,
                action,
                reward: step.reward.reshape([k, n, 1]),
                next_obs: step.next_obs.reshape([k, n, w]),
                terminated: step.terminated.reshape([k, n, 1]),
            });
            obs = step.obs.reshape([k, n, w]);
            if !demo_states.is_empty() {
                let fade = 1.0 - self.counters.env_steps as f64 / c.psac.demo_reset_steps as f64;
                let share = c.psac.demo_reset * fade.max(0.0);
                if share > 0.0 {
                    let restarted = self.env.demo_reset(share, &demo_states, &mut reset_rng)?;
                    if restarted > 0 {
                        obs = self.env.observations().reshape([k, n, w]);
                    }
                }
            }
            // Env steps per member: each member's budget is the config's, whatever K is.
            self.counters.env_steps += n as u64;
            self.counters.vector_steps += 1;
            // Learn: a few gradient steps on uniform minibatches of the ring.
            if self.counters.env_steps > learning_starts && self.replay.len >= batch {
                for _ in 0..updates_per_step {
                    let s = match c.train.algo {
                        Algo::Psac => self.sac.learn_guided(
                            &self.replay,
                            crate::sac::config::online_guide(c, self.counters.env_steps),
                            c.psac.mc_floor,
                        ),
                        Algo::Dsac => self.sac.learn_from(&self.replay),
                    };
                    self.counters.updates += 1;
                    stats.add(s, self.counters.updates);
                }
            }
        }
        Ok(stats)
    }

    /// The epoch's ended episodes, per member: one by one where the env gives them (a row
    /// each in episodes.csv), else their statistics alone.
    fn close_episodes(&mut self) -> Result<Vec<EpisodeStats>, TrainError> {
        let k = self.sac.k;
        let n = self.env.num_envs();
        Ok(match self.env.take_episodes() {
            Some(ended) => {
                let per = (n / k).max(1);
                let rows: Vec<metrics::EpisodeRow> = ended
                    .iter()
                    .map(|(i, e, ago)| metrics::EpisodeRow {
                        r: e.ret as f64,
                        l: e.length,
                        t: self.counters.wall_s,
                        env_step: self.counters.env_steps.saturating_sub(ago * n as u64),
                        member: i / per,
                        instance: i % per,
                        outcome: e.outcome.name().into(),
                    })
                    .collect();
                metrics::append_episodes(&self.dir, &rows).map_err(file_err)?;
                EpisodeStats::per_member(ended.iter().map(|(i, e, _)| (*i, e)), n, k)
            }
            None => self.env.take_episode_stats(k),
        })
    }

    /// Stops the members whose update statistics went non-finite this epoch (`bad`); fails
    /// when none is left (the last good checkpoint stays).
    fn stop_non_finite(&mut self, bad: &[Option<NonFinite>]) -> Result<(), TrainError> {
        let mut first_new: Option<(usize, &'static str, u64)> = None;
        for (m, b) in bad.iter().enumerate() {
            if let (Some((quantity, update)), None) = (b, &self.stopped[m]) {
                self.stopped[m] = Some(Stopped {
                    quantity: quantity.to_string(),
                    update: *update,
                    epoch: self.counters.epoch,
                });
                if first_new.is_none_or(|(_, _, u)| *update < u) {
                    first_new = Some((m, quantity, *update));
                }
            }
        }
        if let Some((member, quantity, update)) = first_new {
            if self.stopped.iter().all(Option::is_some) {
                // Nobody left: the run stops, its last good checkpoint stays.
                return Err(TrainError::NonFinite {
                    quantity,
                    member,
                    update,
                    epoch: self.counters.epoch,
                    dir: self.dir.display().to_string(),
                });
            }
            let alive: Vec<bool> = self.stopped.iter().map(Option::is_none).collect();
            self.sac.stop_members(&alive);
        }
        Ok(())
    }
}
