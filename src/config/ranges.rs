//! The integers that the engine later narrows must fit the narrow type.

use super::validator::Validator;
use super::{Algo, Config, Distribution};

/// The most fitness samples per trajectory (`pso.samples`).
pub const MAX_SAMPLES: u64 = 1 << 16;
/// The most corrective demonstrations per waypoint (`psac.perturb_count`).
pub const MAX_PERTURB: u64 = 4096;
/// The most swarm runs per scenario (`psac.plans`).
pub const MAX_PLANS: u64 = 1024;

impl Config {
    /// Integers that the engine later narrows (`as u32` for the kernels' uniforms, indices and
    /// counters, `as i32` for Adam's step exponent) must fit the narrow type, so that nothing
    /// wraps around silently.
    pub(super) fn validate_ranges(&self, v: &mut Validator) {
        const U32: u64 = u32::MAX as u64;
        let e = &self.env;
        v.at_most(
            "env.num_envs",
            e.num_envs,
            U32,
            "instances are indexed in u32 by the env and its kernel",
        );
        v.at_most(
            "env.max_episode_steps",
            e.max_episode_steps,
            U32,
            "the episode step counter is a u32",
        );
        let s = &self.scenario;
        v.at_most(
            "scenario.count",
            s.count,
            U32,
            "scenarios are indexed in u32 by the kernels",
        );
        let p = &self.pso;
        if v.at_most(
            "pso.population",
            p.population,
            U32,
            "particles are indexed in u32 by the swarm kernels and the CPU twin's random streams",
        ) && s.count as u64 <= U32
        {
            let particles = (p.population as u128) * (s.count as u128);
            if particles > U32 as u128 && s.count > 0 {
                v.fail(
                    "pso.population",
                    p.population,
                    format!(
                        "at most {} with scenario.count = {}: pso.population · scenario.count = \
                         {particles} particles, more than {U32} (particles are indexed in u32)",
                        U32 / s.count as u64,
                        s.count
                    ),
                );
            }
        }
        v.at_most(
            "pso.iterations",
            p.iterations,
            U32,
            "the swarms' iteration counter is a u32",
        );
        v.at_most(
            "pso.samples",
            p.samples,
            U32,
            "the fitness kernel's sample count is a u32",
        );
        // Every scenario's wires are laid end to end in one buffer with u32 offsets.
        let (per_scenario, key) = match s.distribution {
            Distribution::Fixed => (s.wires.len(), "scenario.wires"),
            Distribution::Random => (s.random.wires_max, "scenario.random.wires_max"),
        };
        let wires = (per_scenario as u128) * (s.count as u128);
        if wires > U32 as u128 {
            v.fail(
                key,
                per_scenario,
                format!(
                    "at most {} wires per scenario with scenario.count = {}: {wires} wires in all, \
                     more than {U32} (wire offsets are u32)",
                    U32 / s.count.max(1) as u64,
                    s.count
                ),
            );
        }
        self.validate_bounds(v);
    }

    /// Work that a value makes run for hours or days without end in sight, bounded far above
    /// any useful setting; Adam's step count within its i32 exponent.
    fn validate_bounds(&self, v: &mut Validator) {
        const U32: u64 = u32::MAX as u64;
        let (e, p) = (&self.env, &self.pso);
        v.at_most(
            "pso.samples",
            p.samples,
            MAX_SAMPLES,
            "each of a swarm's fitness evaluations samples its trajectory this many times",
        );
        v.at_most(
            "psac.perturb_count",
            self.psac.perturb_count,
            MAX_PERTURB,
            "corrective episodes per waypoint of every plan",
        );
        v.at_most(
            "psac.plans",
            self.psac.plans,
            MAX_PLANS,
            "whole swarm runs per scenario",
        );
        v.at_most(
            "train.eval_episodes",
            self.train.eval_episodes,
            U32,
            "evaluation episodes are indexed in u32",
        );
        // Adam's bias correction raises β to the step count as an i32.
        const I32: u128 = i32::MAX as u128;
        let t = &self.train;
        if self.psac.pretrain_steps as u128 > I32 {
            v.fail(
                "psac.pretrain_steps",
                self.psac.pretrain_steps,
                format!("at most {I32} (Adam's step count is an i32 exponent)"),
            );
        } else if e.num_envs > 0 {
            let updates = self.gradient_steps();
            if updates > I32 {
                v.fail(
                    "train.updates_per_step",
                    t.updates_per_step,
                    format!(
                        "small enough that the run's gradient steps (⌈run.env_steps / \
                         env.num_envs⌉ · train.updates_per_step + psac.pretrain_steps = {updates}) \
                         stay at most {I32} (Adam's step count is an i32 exponent)"
                    ),
                );
            }
        }
    }

    /// Gradient steps of a run, at most: ⌈run.env_steps / env.num_envs⌉ vector steps times
    /// `train.updates_per_step`, plus P-SAC's `psac.pretrain_steps`.
    pub(super) fn gradient_steps(&self) -> u128 {
        let vector_steps = (self.run.env_steps as u128).div_ceil(self.env.num_envs.max(1) as u128);
        let pretrain = if self.train.algo == Algo::Psac {
            self.psac.pretrain_steps as u128
        } else {
            0
        };
        vector_steps * self.train.updates_per_step as u128 + pretrain
    }
}
