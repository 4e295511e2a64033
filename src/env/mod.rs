//! The batched environment of SPEC §5: N instances stepping together, masked auto-reset in the
//! same step, `terminated` and `truncated` kept apart.
//!
//! Observation (30 values, row-major `[N, 30]`): `q` (now), `q_l` (previous), `q_g`, `d`
//! (per-link distance to the nearest wire now, capped at `env.distance_cap`), `d_l` (the same
//! at the previous step); with `env.observation = "extended"` 18 more (48): per link the vector
//! to its nearest wire, as long as the link's margin to it, capped like `d`
//! ([`crate::model::link_wire_vectors`]); with `"gradient"` 6 more (54): per joint the
//! derivative of the smallest link margin ([`crate::model::margin_gradient`]). Action: `Δq ∈ [−1, 1]^6` (clipped to the action space), transition
//! `q ← q + α_s Δq`. A finished instance starts over from its scenario's start in the same
//! step: the step returns the true final observation (`next_obs`, for the replay buffer) and
//! the reset one (`obs`, what the agent sees next). Instance i plays scenario `i mod count`.
//!
//! Three implementations behind [`VecEnv`] (host actions and observations), one [`open`]
//! choosing among them: [`cpu::CpuEnv`] (rayon over the float64 model, the reference),
//! [`simd::SimdEnv`] (the vectorised float32 engine, 16 instances per instruction) and the
//! device env [`gpu::GpuEnv`] (`shaders/env.wgsl`). The learner sees each through
//! [`tensor::TensorEnv`] (observations and actions as tensors on its device): a CPU env
//! wrapped in [`tensor::HostEnv`], or the device env itself, which shares its wgpu device with
//! burn.

pub mod cpu;
pub mod drive;
pub mod gpu;
pub mod rows;
mod setup;
pub mod simd;
pub mod tensor;

pub use crate::model::Outcome;
pub use rows::Rows;
pub use setup::EnvSetup;

use crate::error::InputError;
use crate::model::{Observation, RewardKind, JOINTS};

/// A finished episode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Episode {
    /// Its return (sum of rewards).
    pub ret: f32,
    /// Its length (steps).
    pub length: u32,
    /// How it ended.
    pub outcome: Outcome,
}

/// The outcome of one step of every instance.
#[derive(Debug, Clone)]
pub struct StepBatch {
    /// True next observations (before any reset).
    pub next_obs: Rows<f32>,
    /// Observations after auto-reset (what the agent sees next).
    pub obs: Rows<f32>,
    /// Rewards.
    pub reward: Vec<f32>,
    /// Reward branch.
    pub kind: Vec<RewardKind>,
    /// Success, out of range or collision: a terminal state for the bootstrap.
    pub terminated: Vec<bool>,
    /// The time limit without termination: not a terminal state.
    pub truncated: Vec<bool>,
    /// The episode that ended at this step, per instance.
    pub episode: Vec<Option<Episode>>,
}

impl StepBatch {
    /// No instances yet, observations of `width` values (a buffer for a step to fill).
    pub fn empty(width: usize) -> StepBatch {
        StepBatch {
            next_obs: Rows::new(width),
            obs: Rows::new(width),
            reward: Vec::new(),
            kind: Vec::new(),
            terminated: Vec::new(),
            truncated: Vec::new(),
            episode: Vec::new(),
        }
    }
}

/// N environment instances stepping together.
pub trait VecEnv {
    /// Instances.
    fn num_envs(&self) -> usize;
    /// Restarts every instance from the start of its first scenario (`EnvSetup::scenario_of`).
    fn reset(&mut self);
    /// The current observations (a read-back on the device).
    fn observations(&mut self) -> Rows<f32>;
    /// Values per observation (`env.observation`'s width).
    fn obs_width(&self) -> usize;
    /// One step of every instance with host actions.
    fn step(&mut self, actions: &[[f32; JOINTS]]) -> StepBatch;
    /// [`VecEnv::step`] into `out`, whose vectors an env may reuse from step to step.
    fn step_into(&mut self, actions: &[[f32; JOINTS]], out: &mut StepBatch) {
        *out = self.step(actions);
    }
    /// Where it runs, for reports.
    fn backend(&self) -> String;
    /// Everything a checkpoint needs to continue the episodes in flight.
    fn save_state(&mut self) -> EnvState;
    /// Puts back a [`VecEnv::save_state`]; fails when the instance count differs.
    fn restore_state(&mut self, state: &EnvState) -> Result<(), InputError>;
    /// Restarts instance `i` from the observation `obs` (a new episode: no steps, no return);
    /// P-SAC's resets to D1 states. Environments that cannot say so.
    fn start_from(&mut self, i: usize, obs: &[f64]) -> Result<(), InputError> {
        let _ = (i, obs);
        Err(no_given_starts(&self.backend()))
    }
}

/// An env behind a box (what [`open`] returns) is an env: every method, the provided ones too,
/// is the boxed env's own.
impl<E: VecEnv + ?Sized> VecEnv for Box<E> {
    fn num_envs(&self) -> usize {
        (**self).num_envs()
    }
    fn reset(&mut self) {
        (**self).reset()
    }
    fn observations(&mut self) -> Rows<f32> {
        (**self).observations()
    }
    fn obs_width(&self) -> usize {
        (**self).obs_width()
    }
    fn step(&mut self, actions: &[[f32; JOINTS]]) -> StepBatch {
        (**self).step(actions)
    }
    fn step_into(&mut self, actions: &[[f32; JOINTS]], out: &mut StepBatch) {
        (**self).step_into(actions, out)
    }
    fn backend(&self) -> String {
        (**self).backend()
    }
    fn save_state(&mut self) -> EnvState {
        (**self).save_state()
    }
    fn restore_state(&mut self, state: &EnvState) -> Result<(), InputError> {
        (**self).restore_state(state)
    }
    fn start_from(&mut self, i: usize, obs: &[f64]) -> Result<(), InputError> {
        (**self).start_from(i, obs)
    }
}

/// The environment of `setup` on `backend`: the device env on a GPU context, else the CPU
/// engine `engine` (`env.cpu_engine`: the float64 twin or the vectorised float32 engine).
pub fn open<'b>(
    setup: EnvSetup,
    engine: crate::config::CpuEngine,
    backend: &'b crate::gpu::device::Backend,
) -> Result<Box<dyn VecEnv + Send + 'b>, InputError> {
    Ok(match backend {
        crate::gpu::device::Backend::Cpu => match engine {
            crate::config::CpuEngine::F64 => Box::new(cpu::CpuEnv::new(setup)),
            crate::config::CpuEngine::Simd => Box::new(crate::env::simd::SimdEnv::new(setup)?),
        },
        crate::gpu::device::Backend::Gpu(ctx) => {
            Box::new(crate::env::gpu::GpuEnv::new(ctx, setup)?)
        }
    })
}

/// The env of `setup` as a learner on `device` sees it ([`tensor::TensorEnv`]): [`open`]'s
/// CPU engine behind a host-to-tensor view, or the device env sharing `backend`'s device with
/// the learner (`device` is then its burn device).
pub fn open_learner<'b>(
    setup: EnvSetup,
    engine: crate::config::CpuEngine,
    backend: &'b crate::gpu::device::Backend,
    device: &burn::tensor::Device,
) -> Result<Box<dyn tensor::TensorEnv + 'b>, InputError> {
    Ok(match backend {
        crate::gpu::device::Backend::Cpu => {
            Box::new(tensor::HostEnv::new(open(setup, engine, backend)?, device))
        }
        crate::gpu::device::Backend::Gpu(ctx) => {
            Box::new(crate::env::gpu::GpuEnv::with_learner(ctx, setup, device)?)
        }
    })
}

/// Why an environment on `backend` cannot restart episodes from given states (P-SAC's
/// `psac.demo_reset`): only the CPU env can.
pub fn no_given_starts(backend: &str) -> InputError {
    InputError::about(
        "psac.demo_reset",
        format!("needs the CPU env ({backend} cannot start an episode from a given state)"),
    )
}

/// The episodes in flight: observations, steps and returns so far, per instance.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EnvState {
    /// `[N, width]` observations (30, 48 extended or 54 gradient).
    pub obs: Vec<f64>,
    /// Steps of the current episode.
    pub steps: Vec<u32>,
    /// Return of the current episode so far.
    pub returns: Vec<f64>,
    /// Episodes each instance has begun before the current one (where the start noise is
    /// drawn from); empty in environments without start noise.
    #[serde(default)]
    pub episodes: Vec<u64>,
    /// Per instance: its episode in flight started from a D1 state (psac.demo_reset), so it
    /// is not counted in the statistics; empty when none did.
    #[serde(default)]
    pub demo_started: Vec<bool>,
    /// Per instance: the scenario of its episode in flight; empty when every instance is on
    /// its first scenario (`EnvSetup::scenario_of`, as in checkpoints older than cycling).
    #[serde(default)]
    pub scenarios: Vec<u32>,
}

impl EnvState {
    /// Instances `range` alone (one member's slice of a batched run's environment).
    pub fn slice(&self, range: std::ops::Range<usize>) -> EnvState {
        let w = self.obs.len() / self.steps.len().max(1);
        EnvState {
            obs: self.obs[range.start * w..range.end * w].to_vec(),
            steps: self.steps[range.clone()].to_vec(),
            returns: self.returns[range.clone()].to_vec(),
            episodes: self
                .episodes
                .get(range.clone())
                .map(<[u64]>::to_vec)
                .unwrap_or_default(),
            demo_started: self
                .demo_started
                .get(range.clone())
                .map(<[bool]>::to_vec)
                .unwrap_or_default(),
            scenarios: self
                .scenarios
                .get(range)
                .map(<[u32]>::to_vec)
                .unwrap_or_default(),
        }
    }

    /// The scenario of each instance's episode in flight: the saved ones (each checked
    /// against `setup`'s scenario count), else `setup`'s first ones.
    pub fn scenarios_or(&self, setup: &EnvSetup) -> Result<Vec<u32>, InputError> {
        if self.scenarios.is_empty() {
            return Ok(setup.scenario_of.clone());
        }
        let count = setup.scenarios.len();
        if self.scenarios.len() != setup.num_envs() {
            return Err(InputError::new(
                "env.num_envs (all members)",
                setup.num_envs(),
                format!(
                    "the saved environment has scenarios for {} instances",
                    self.scenarios.len()
                ),
            ));
        }
        if let Some(&s) = self.scenarios.iter().find(|&&s| s as usize >= count) {
            return Err(InputError::new(
                "scenario.count",
                count,
                format!("the saved environment plays scenario {s}; this run has {count}"),
            ));
        }
        Ok(self.scenarios.clone())
    }

    /// Checks that the state is for `n` instances observing `observation`.
    pub fn check(&self, n: usize, observation: Observation) -> Result<(), InputError> {
        if self.steps.len() != n || self.returns.len() != n {
            return Err(InputError::new(
                "env.num_envs (all members)",
                n,
                format!(
                    "the saved environment has {} instances, this one {n}",
                    self.steps.len()
                ),
            ));
        }
        let width = observation.width();
        if self.obs.len() != n * width {
            return Err(InputError::new(
                "env.observation",
                observation.name(),
                format!(
                    "the saved environment observes {} values per instance, this one {width}",
                    self.obs.len() / n.max(1)
                ),
            ));
        }
        Ok(())
    }
}
