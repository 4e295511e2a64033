//! `psac rollout`: run a fixed policy in the vectorised environment and count how episodes end.
//!
//! Policies: `random` (uniform actions in [−1, 1]⁶, seeded by run.seed), `straight` (heads for
//! the goal in joint space: `a = clip((q_g − q)/α_s, −1, 1)`), `pso` (replays the PSO plan of
//! each instance's scenario, resampled into waypoints at most α_s apart on every joint).

use crate::env::drive::{drive, Observed};
use crate::env::{EnvSetup, Outcome, VecEnv};
use crate::model::JOINTS;
use rand::{Rng, SeedableRng};
use serde::Serialize;
use std::collections::HashMap;
use std::ops::ControlFlow;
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
/// `Policy::Pso`); `setup` is the env's (the scenario of each instance's first episode, and
/// the ones it moves on to).
pub fn rollout(
    env: &mut dyn VecEnv,
    policy: Policy,
    steps: usize,
    step_size: f64,
    seed: u64,
    plans: &[Vec<[f64; JOINTS]>],
    setup: &EnvSetup,
) -> RolloutReport {
    let scenario = std::cell::RefCell::new(setup.scenario_of.clone());
    let n = env.num_envs();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut counts: HashMap<Outcome, usize> = HashMap::new();
    let mut returns = 0.0f64;
    let start = Instant::now();
    let mut act = |o: &Observed| -> Vec<[f32; JOINTS]> {
        (0..n)
            .map(|i| match policy {
                Policy::Random => std::array::from_fn(|_| rng.random_range(-1.0..=1.0)),
                Policy::Straight => std::array::from_fn(|j| {
                    ((o.obs[i][2 * JOINTS + j] - o.obs[i][j]) as f64 / step_size).clamp(-1.0, 1.0)
                        as f32
                }),
                Policy::Pso => {
                    let w = &plans[scenario.borrow()[i] as usize];
                    let k = o.episode_steps[i] as usize;
                    if k + 1 < w.len() {
                        std::array::from_fn(|j| ((w[k + 1][j] - w[k][j]) / step_size) as f32)
                    } else {
                        [0.0; JOINTS]
                    }
                }
            })
            .collect()
    };
    drive(
        env,
        steps,
        |_, o| act(o),
        |t| {
            let mut scenario = scenario.borrow_mut();
            for (i, e) in t.step.episode.iter().enumerate() {
                if let Some(e) = e {
                    *counts.entry(e.outcome).or_default() += 1;
                    returns += e.ret as f64;
                    scenario[i] = setup.next_scenario(scenario[i]);
                }
            }
            ControlFlow::Continue(())
        },
    );
    let wall = start.elapsed().as_secs_f64();
    let episodes: usize = counts.values().sum();
    let rate = |o: Outcome| counts.get(&o).copied().unwrap_or(0) as f64 / episodes.max(1) as f64;
    RolloutReport {
        backend: env.backend(),
        policy,
        envs: n,
        steps,
        episodes,
        success_rate: rate(Outcome::Success),
        collision_rate: rate(Outcome::Collision),
        out_of_range_rate: rate(Outcome::OutOfRange),
        timeout_rate: rate(Outcome::Timeout),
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
