//! The environment as the learner sees it: observations in, actions out, as tensors on the
//! learner's device. Two implementations: [`HostEnv`] over the CPU twin (the learner on a CPU
//! backend, where host memory *is* the device) and the device env
//! `crate::env::gpu::GpuEnv`, where the env kernels and burn share one wgpu device and
//! data moves by device-side copies only.

use super::{EnvState, Episode, Outcome, Rows, VecEnv};
use crate::error::InputError;
use crate::model::JOINTS;
use burn::tensor::{Device, Tensor, TensorData};

/// One step's tensors, `[N, ·]` over all instances.
#[derive(Debug, Clone)]
pub struct StepTensors {
    /// Observations after auto-reset (what the policy sees next).
    pub obs: Tensor<2>,
    /// True next observations (for the replay buffer).
    pub next_obs: Tensor<2>,
    /// Rewards, `[N, 1]`.
    pub reward: Tensor<2>,
    /// 1 for a terminal step (success, collision, out of range), else 0; `[N, 1]`.
    pub terminated: Tensor<2>,
}

/// How the episodes that ended since the last call went, for one member's instances.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EpisodeStats {
    /// Episodes ended.
    pub episodes: u64,
    /// Reached the goal.
    pub success: u64,
    /// Hit a wire.
    pub collision: u64,
    /// Left the joint range.
    pub out_of_range: u64,
    /// Hit the time limit.
    pub timeout: u64,
    /// Sum of their returns.
    pub return_sum: f64,
}

impl EpisodeStats {
    /// The counter of `outcome`.
    pub fn count_of(&mut self, outcome: Outcome) -> &mut u64 {
        match outcome {
            Outcome::Success => &mut self.success,
            Outcome::Collision => &mut self.collision,
            Outcome::OutOfRange => &mut self.out_of_range,
            Outcome::Timeout => &mut self.timeout,
        }
    }

    /// Counts one episode.
    pub fn add(&mut self, e: &Episode) {
        self.episodes += 1;
        *self.count_of(e.outcome) += 1;
        self.return_sum += e.ret as f64;
    }

    /// The statistics of `episodes` (instance, episode), in their order, for `members` equal
    /// slices of `n` instances.
    pub fn per_member<'a>(
        episodes: impl IntoIterator<Item = (usize, &'a Episode)>,
        n: usize,
        members: usize,
    ) -> Vec<EpisodeStats> {
        let per = n / members;
        let mut out = vec![EpisodeStats::default(); members];
        for (i, e) in episodes {
            out[i / per].add(e);
        }
        out
    }
}

/// N instances stepping together, seen through tensors.
pub trait TensorEnv {
    /// Instances.
    fn num_envs(&self) -> usize;
    /// The current observations `[N, width]`.
    fn observations(&mut self) -> Tensor<2>;
    /// Values per observation (`env.observation`'s width).
    fn obs_width(&self) -> usize;
    /// Steps every instance with `actions: [N, 6]`.
    fn step(&mut self, actions: Tensor<2>) -> StepTensors;
    /// Episode statistics since the last call, for `members` equal slices of the instances
    /// (a read-back on the device: call it per epoch, not per step).
    fn take_episode_stats(&mut self, members: usize) -> Vec<EpisodeStats>;
    /// Instead of [`TensorEnv::take_episode_stats`], the episodes it would count, one by one:
    /// (instance, the episode, how many vector steps ago it ended: 0 = at the last step).
    /// `None` where the environment keeps only sums (the device env: its statistics stay on
    /// the device).
    fn take_episodes(&mut self) -> Option<Vec<(usize, Episode, u64)>> {
        None
    }
    /// The episodes in flight (for a checkpoint).
    fn save_state(&mut self) -> EnvState;
    /// Puts back [`TensorEnv::save_state`].
    fn restore_state(&mut self, state: &EnvState) -> Result<(), InputError>;
    /// Restarts the instances whose episode ended at the last step from D1 states: each with
    /// probability `share` (drawn from `rng`), from `states[j]`, j uniform. Their episodes are
    /// left out of the statistics. Returns how many were restarted.
    fn demo_reset(
        &mut self,
        share: f64,
        states: &Rows<f32>,
        rng: &mut rand_chacha::ChaCha8Rng,
    ) -> Result<usize, InputError> {
        let _ = (share, states, rng);
        Err(super::no_given_starts(&self.backend()))
    }
    /// Whether [`TensorEnv::demo_reset`] can restart instances from given states.
    fn takes_given_starts(&self) -> bool {
        false
    }
    /// Where the environment and the learner run.
    fn backend(&self) -> String;
}

/// A host environment (the CPU twin) feeding a learner on a CPU backend.
pub struct HostEnv<E: VecEnv> {
    env: E,
    device: Device,
    obs: Rows<f32>,
    /// The episodes ended since the last take: instance, episode, the vector step that ended it.
    stats: Vec<(usize, Episode, u64)>,
    /// Vector steps taken.
    steps: u64,
    /// Instances whose episode ended at the last step.
    ended: Vec<usize>,
    /// Instances whose episode in flight started from a D1 state (not counted).
    demo_started: Vec<bool>,
}

impl<E: VecEnv> HostEnv<E> {
    /// Wraps `env` for a learner on `device`.
    pub fn new(mut env: E, device: &Device) -> HostEnv<E> {
        let obs = env.observations();
        let n = obs.len();
        HostEnv {
            env,
            device: device.clone(),
            obs,
            stats: Vec::new(),
            steps: 0,
            ended: Vec::new(),
            demo_started: vec![false; n],
        }
    }

    /// The wrapped environment.
    pub fn inner(&mut self) -> &mut E {
        &mut self.env
    }
}

/// Observation rows to an `[N, width]` tensor.
pub fn obs_tensor(rows: &Rows<f32>, device: &Device) -> Tensor<2> {
    Tensor::from_data(
        TensorData::new(rows.as_flat().to_vec(), [rows.len(), rows.width()]),
        device,
    )
}

/// `[N, d]` rows to a tensor.
pub fn rows_tensor<const C: usize>(rows: &[[f32; C]], device: &Device) -> Tensor<2> {
    let flat: Vec<f32> = rows.iter().flatten().copied().collect();
    Tensor::from_data(TensorData::new(flat, [rows.len(), C]), device)
}

/// `[N]` values to an `[N, 1]` tensor.
pub fn column_tensor(values: Vec<f32>, device: &Device) -> Tensor<2> {
    let n = values.len();
    Tensor::from_data(TensorData::new(values, [n, 1]), device)
}

/// A `[N, C]` tensor's rows on the host (a read-back).
pub fn tensor_rows<const C: usize>(t: Tensor<2>) -> Vec<[f32; C]> {
    let v: Vec<f32> = t.into_data().try_into_vec().expect("float32 tensor");
    v.chunks_exact(C)
        .map(|c| c.try_into().expect("C columns"))
        .collect()
}

impl<E: VecEnv> TensorEnv for HostEnv<E> {
    fn num_envs(&self) -> usize {
        self.env.num_envs()
    }

    fn observations(&mut self) -> Tensor<2> {
        obs_tensor(&self.obs, &self.device)
    }

    fn obs_width(&self) -> usize {
        self.env.obs_width()
    }

    fn step(&mut self, actions: Tensor<2>) -> StepTensors {
        let actions: Vec<[f32; JOINTS]> = tensor_rows(actions);
        let b = self.env.step(&actions);
        self.steps += 1;
        self.ended.clear();
        for (i, e) in b.episode.iter().enumerate() {
            if let Some(e) = e {
                // Success and the rest count only for episodes from the real start.
                if !std::mem::take(&mut self.demo_started[i]) {
                    self.stats.push((i, *e, self.steps));
                }
                self.ended.push(i);
            }
        }
        self.obs.clone_from(&b.obs);
        StepTensors {
            obs: obs_tensor(&b.obs, &self.device),
            next_obs: obs_tensor(&b.next_obs, &self.device),
            reward: column_tensor(b.reward, &self.device),
            terminated: column_tensor(
                b.terminated
                    .iter()
                    .map(|&t| if t { 1.0 } else { 0.0 })
                    .collect(),
                &self.device,
            ),
        }
    }

    fn take_episode_stats(&mut self, members: usize) -> Vec<EpisodeStats> {
        let n = self.num_envs();
        let stats =
            EpisodeStats::per_member(self.stats.iter().map(|(i, e, _)| (*i, e)), n, members);
        self.stats.clear();
        stats
    }

    fn take_episodes(&mut self) -> Option<Vec<(usize, Episode, u64)>> {
        let now = self.steps;
        Some(
            self.stats
                .drain(..)
                .map(|(i, e, s)| (i, e, now - s))
                .collect(),
        )
    }

    fn save_state(&mut self) -> EnvState {
        let mut s = self.env.save_state();
        if self.demo_started.iter().any(|&d| d) {
            s.demo_started.clone_from(&self.demo_started);
        }
        s
    }

    fn restore_state(&mut self, state: &EnvState) -> Result<(), InputError> {
        self.env.restore_state(state)?;
        self.obs = self.env.observations();
        let n = self.obs.len();
        self.demo_started = if state.demo_started.len() == n {
            state.demo_started.clone()
        } else {
            vec![false; n]
        };
        self.ended.clear();
        Ok(())
    }

    fn takes_given_starts(&self) -> bool {
        true
    }
    fn demo_reset(
        &mut self,
        share: f64,
        states: &Rows<f32>,
        rng: &mut rand_chacha::ChaCha8Rng,
    ) -> Result<usize, InputError> {
        use rand::Rng;
        if states.is_empty() || share <= 0.0 {
            return Ok(0);
        }
        let mut n = 0;
        for &i in &self.ended {
            if rng.random::<f64>() < share {
                let s = &states[rng.random_range(0..states.len())];
                let s64: Vec<f64> = s.iter().map(|&x| f64::from(x)).collect();
                self.env.start_from(i, &s64)?;
                self.obs[i].copy_from_slice(s);
                self.demo_started[i] = true;
                n += 1;
            }
        }
        Ok(n)
    }

    fn backend(&self) -> String {
        let learner = if self.device == Device::flex() {
            "burn flex (CPU)".to_string()
        } else {
            format!("{:?}", self.device)
        };
        format!("env {}, learner {learner}", self.env.backend())
    }
}
