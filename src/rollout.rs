//! `psac rollout`: run a fixed policy in the vectorised environment and count how episodes end.
//!
//! Policies: `random` (uniform actions in [−1, 1]⁶, seeded by run.seed), `straight` (heads for
//! the goal in joint space: `a = clip((q_g − q)/α_s, −1, 1)`), `pso` (replays the PSO plan of
//! each instance's scenario, resampled into waypoints at most α_s apart on every joint).

use crate::env::{VecEnv, OBS};
use crate::model::{RewardKind, JOINTS};
use rand::{Rng, SeedableRng};
use serde::Serialize;
use std::time::Instant;

/// A fixed policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Policy {
    /// Uniform random actions.
    Random,
    /// Straight to the goal in joint space.
    Straight,
    /// Replay the PSO plan.
    Pso,
}

/// How the episodes of a rollout ended.
#[derive(Debug, Clone, Serialize)]
pub struct RolloutReport {
    /// Where the environment ran.
    pub backend: String,
    /// The policy.
    pub policy: Policy,
    /// Instances.
    pub envs: usize,
    /// Vector steps.
    pub steps: usize,
    /// Episodes that ended.
    pub episodes: usize,
    /// Fraction that reached the goal.
    pub success_rate: f64,
    /// Fraction that hit a wire.
    pub collision_rate: f64,
    /// Fraction that left the joint range.
    pub out_of_range_rate: f64,
    /// Fraction that hit the time limit.
    pub timeout_rate: f64,
    /// Mean episode return.
    pub mean_return: f64,
    /// Env steps per second (instances × steps / wall time, policy included).
    pub env_steps_per_s: f64,
}

/// Runs `policy` for `steps` vector steps. `plans[s]` are the waypoints of scenario s (for
/// `Policy::Pso`), `scenario_of[i]` the scenario of instance i.
pub fn rollout(
    env: &mut dyn VecEnv,
    policy: Policy,
    steps: usize,
    step_size: f64,
    seed: u64,
    plans: &[Vec<[f64; JOINTS]>],
    scenario_of: &[u32],
) -> RolloutReport {
    let n = env.num_envs();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut obs: Vec<[f32; OBS]> = env.observations();
    let mut k = vec![0usize; n];
    let mut counts = [0usize; 4];
    let mut returns = 0.0f64;
    let start = Instant::now();
    for _ in 0..steps {
        let actions: Vec<[f32; JOINTS]> = (0..n)
            .map(|i| match policy {
                Policy::Random => std::array::from_fn(|_| rng.random_range(-1.0..=1.0)),
                Policy::Straight => std::array::from_fn(|j| {
                    ((obs[i][2 * JOINTS + j] - obs[i][j]) as f64 / step_size).clamp(-1.0, 1.0)
                        as f32
                }),
                Policy::Pso => {
                    let w = &plans[scenario_of[i] as usize];
                    if k[i] + 1 < w.len() {
                        std::array::from_fn(|j| ((w[k[i] + 1][j] - w[k[i]][j]) / step_size) as f32)
                    } else {
                        [0.0; JOINTS]
                    }
                }
            })
            .collect();
        let b = env.step(&actions);
        for (ki, episode) in k.iter_mut().zip(&b.episode) {
            *ki += 1;
            if let Some(e) = episode {
                counts[e.kind.code() as usize] += 1;
                returns += e.ret as f64;
                *ki = 0;
            }
        }
        obs = b.obs;
    }
    let wall = start.elapsed().as_secs_f64();
    let episodes: usize = counts.iter().sum();
    let rate = |kind: RewardKind| counts[kind.code() as usize] as f64 / episodes.max(1) as f64;
    RolloutReport {
        backend: env.backend(),
        policy,
        envs: n,
        steps,
        episodes,
        success_rate: rate(RewardKind::Success),
        collision_rate: rate(RewardKind::Collision),
        out_of_range_rate: rate(RewardKind::OutOfRange),
        timeout_rate: rate(RewardKind::None),
        mean_return: returns / episodes.max(1) as f64,
        env_steps_per_s: (n * steps) as f64 / wall,
    }
}

impl RolloutReport {
    /// A short text report.
    pub fn table(&self) -> String {
        format!(
            "rollout: policy {:?}, {} envs × {} steps on {}\n\
             episodes {}: success {:.1}%, collision {:.1}%, out of range {:.1}%, timeout {:.1}%\n\
             mean return {:.3}; {:.3e} env-steps/s\n",
            self.policy,
            self.envs,
            self.steps,
            self.backend,
            self.episodes,
            100.0 * self.success_rate,
            100.0 * self.collision_rate,
            100.0 * self.out_of_range_rate,
            100.0 * self.timeout_rate,
            self.mean_return,
            self.env_steps_per_s
        )
    }
}
