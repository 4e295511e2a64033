//! D1's rows on the host: the plans' transitions with their return-to-go, and the random-action
//! transitions beside them.

use crate::env::drive::{drive, Observed, Transition};
use crate::env::tensor::{column_tensor, obs_tensor, rows_tensor};
use crate::env::Rows;
use crate::env::{cpu::CpuEnv, Outcome, StepBatch};
use crate::model::JOINTS;
use crate::run::Run;
use crate::sac::{Batch, ACT};
use rand::{Rng, SeedableRng};
use serde::Serialize;
use std::ops::ControlFlow;

/// Host transitions, one row each.
#[derive(Debug, Clone)]
pub struct HostTransitions {
    /// s.
    pub obs: Rows<f32>,
    /// a.
    pub action: Vec<[f32; JOINTS]>,
    /// r.
    pub reward: Vec<f32>,
    /// s'.
    pub next_obs: Rows<f32>,
    /// terminated.
    pub terminated: Vec<bool>,
}

impl HostTransitions {
    /// None yet, of observations of `obs_width` values.
    pub fn new(obs_width: usize) -> HostTransitions {
        HostTransitions {
            obs: Rows::new(obs_width),
            action: Vec::new(),
            reward: Vec::new(),
            next_obs: Rows::new(obs_width),
            terminated: Vec::new(),
        }
    }

    /// Rows.
    pub fn len(&self) -> usize {
        self.obs.len()
    }

    /// No rows.
    pub fn is_empty(&self) -> bool {
        self.obs.is_empty()
    }

    /// Instance `i`'s row of transition `t`.
    pub(super) fn push(&mut self, t: &Transition, i: usize) {
        let b: &StepBatch = t.step;
        self.obs.push(&t.obs[i]);
        self.action.push(t.actions[i]);
        self.reward.push(b.reward[i]);
        self.next_obs.push(&b.next_obs[i]);
        self.terminated.push(b.terminated[i]);
    }

    /// Appends every row of `other`.
    pub fn extend(&mut self, other: &HostTransitions) {
        self.obs.extend(&other.obs);
        self.action.extend_from_slice(&other.action);
        self.reward.extend_from_slice(&other.reward);
        self.next_obs.extend(&other.next_obs);
        self.terminated.extend_from_slice(&other.terminated);
    }

    /// As a `[1, n, ·]` batch on `device`.
    pub fn to_batch(&self, device: &burn::tensor::Device) -> Batch {
        let n = self.len();
        let col = |v: Vec<f32>| column_tensor(v, device).reshape([1, n, 1]);
        Batch {
            obs: obs_tensor(&self.obs, device).reshape([1, n, self.obs.width()]),
            action: rows_tensor(&self.action, device).reshape([1, n, ACT]),
            reward: col(self.reward.clone()),
            next_obs: obs_tensor(&self.next_obs, device).reshape([1, n, self.obs.width()]),
            terminated: col(self
                .terminated
                .iter()
                .map(|&t| if t { 1.0 } else { 0.0 })
                .collect()),
        }
    }
}

/// One scenario's part of D1.
#[derive(Debug, Clone, Serialize)]
pub struct PlanDataset {
    /// Scenario index.
    pub scenario: usize,
    /// Waypoints (start and goal included).
    pub waypoints: usize,
    /// Transitions it gave.
    pub transitions: usize,
    /// Its return under the env's reward.
    pub ret: f64,
    /// How the replayed plan ended (`timeout`: its waypoints ran out first).
    pub outcome: Outcome,
}

/// SPEC §7 step 2 for one scenario: the env's own step and reward on the waypoint actions.
/// The episode limit is lifted (a long plan is not cut off); the replay stops at the first
/// terminal step. Returns the transitions and how the replay ended (`Timeout` when the
/// waypoints ran out first).
pub fn plan_transitions(
    run: &Run,
    scenario: usize,
    waypoints: &[[f64; JOINTS]],
) -> (HostTransitions, Outcome) {
    let mut setup = run.env.on(vec![run.problem.scenarios[scenario].clone()]);
    setup.max_steps = u32::MAX;
    let alpha = setup.step_size;
    let mut out = HostTransitions::new(setup.obs_width());
    let mut env = CpuEnv::new(setup);
    let mut outcome = Outcome::Timeout;
    let steps = waypoints.len().saturating_sub(1);
    // a = (q_{k+1} − q_k) / α_s, from the env's current q (float64) so errors do not add up.
    let act = |env: &CpuEnv, o: &Observed| {
        let q = &env.observations_f64()[0];
        let next = waypoints[o.episode_steps[0] as usize + 1];
        vec![std::array::from_fn(|j| ((next[j] - q[j]) / alpha) as f32)]
    };
    drive(&mut env, steps, act, |t| {
        out.push(t, 0);
        match t.step.episode[0] {
            Some(e) => {
                outcome = e.outcome;
                ControlFlow::Break(())
            }
            None => ControlFlow::Continue(()),
        }
    });
    (out, outcome)
}

/// The discounted return-to-go of each step of one episode's `rewards` (its last step
/// terminal): G_t = r_t + γ G_{t+1}, G after the end = 0.
pub fn returns_to_go(rewards: &[f32], gamma: f64) -> Vec<f32> {
    let mut g = 0.0f64;
    let mut out = vec![0.0f32; rewards.len()];
    for (t, &r) in rewards.iter().enumerate().rev() {
        g = r as f64 + gamma * g;
        out[t] = g as f32;
    }
    out
}

/// A standard-normal draw (Box–Muller).
pub(super) fn standard_normal(rng: &mut impl Rng) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>(); // (0, 1]
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// `n` random-action transitions from the problem's scenarios (seeded by run.seed).
pub fn random_transitions(run: &Run, n: usize) -> HostTransitions {
    let envs = run.env.num_envs().min(n.max(1));
    let mut env = CpuEnv::new(run.env.clone().with_instances(envs));
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(run.config.run.seed ^ 0x005E_EDD1);
    let mut out = HostTransitions::new(run.env.obs_width());
    let act = |_: &CpuEnv, _: &Observed| -> Vec<[f32; JOINTS]> {
        (0..envs)
            .map(|_| std::array::from_fn(|_| rng.random_range(-1.0f32..=1.0)))
            .collect()
    };
    drive(&mut env, usize::MAX, act, |t| {
        for i in 0..envs.min(n - out.len()) {
            out.push(t, i);
        }
        if out.len() < n {
            ControlFlow::Continue(())
        } else {
            ControlFlow::Break(())
        }
    });
    out
}
