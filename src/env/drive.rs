//! The one loop that drives a [`VecEnv`] with a policy: `psac rollout`, `psac eval`, P-SAC's
//! plan replays, corrective demonstrations and random transitions all run through [`drive`].
//! (The trainer's own loop works on tensors, through `env::tensor::TensorEnv`.)

use super::{Rows, StepBatch, VecEnv};
use crate::model::JOINTS;
use std::ops::ControlFlow;

/// What the policy sees before a step.
pub struct Observed<'a> {
    /// Every instance's observation (after any auto-reset).
    pub obs: &'a Rows<f32>,
    /// Steps each instance has taken in its current episode.
    pub episode_steps: &'a [u32],
}

/// One step, as `on_step` sees it.
pub struct Transition<'a> {
    /// The observations the actions were chosen from.
    pub obs: &'a Rows<f32>,
    /// The actions.
    pub actions: &'a [[f32; JOINTS]],
    /// What the env returned.
    pub step: &'a StepBatch,
}

/// Steps `env` at most `max_steps` times. Before each step `policy` picks every instance's
/// action (it may read the env, e.g. the CPU env's float64 state); after it `on_step` sees the
/// transition and may stop the loop. Returns the steps taken.
pub fn drive<E: VecEnv + ?Sized>(
    env: &mut E,
    max_steps: usize,
    mut policy: impl FnMut(&E, &Observed) -> Vec<[f32; JOINTS]>,
    mut on_step: impl FnMut(&Transition) -> ControlFlow<()>,
) -> usize {
    let mut obs = env.observations();
    let mut episode_steps = vec![0u32; obs.len()];
    for taken in 0..max_steps {
        let actions = policy(
            env,
            &Observed {
                obs: &obs,
                episode_steps: &episode_steps,
            },
        );
        let step = env.step(&actions);
        for (k, e) in episode_steps.iter_mut().zip(&step.episode) {
            *k = if e.is_some() { 0 } else { *k + 1 };
        }
        let flow = on_step(&Transition {
            obs: &obs,
            actions: &actions,
            step: &step,
        });
        if flow.is_break() {
            return taken + 1;
        }
        obs = step.obs;
    }
    max_steps
}
