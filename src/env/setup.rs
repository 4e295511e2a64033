//! [`EnvSetup`]: what an environment batch needs (the reward, the settings, the scenarios and
//! which instance plays which), and the observation every implementation computes from it.

use crate::config::Config;
use crate::model::{
    link_clearance, link_wire_vectors, margin_gradient, Observation, RewardParams, WIRE_VECTORS,
};
use crate::model::{JOINTS, OBS};
use crate::problem::scenario::Scenario;
use crate::problem::Problem;

/// Everything an environment batch needs.
#[derive(Debug, Clone)]
pub struct EnvSetup {
    /// Reward constants, limits, robot, radii.
    pub reward: RewardParams,
    /// α_s.
    pub step_size: f64,
    /// Actions are clipped to ±this (1 = the action space).
    pub action_limit: f64,
    /// The safety shield's margin s (cm; 0 = off, the paper): a step whose first-order
    /// predicted smallest margin falls below s is moved along the margin's gradient until it
    /// does not ([`crate::model::shield()`]).
    pub shield_margin: f64,
    /// Which shield ([`crate::config::Shield`]).
    pub shield: crate::config::Shield,
    /// Episode limit.
    pub max_steps: u32,
    /// Observation cap of distances (and of the extended observation's vectors).
    pub distance_cap: f64,
    /// What the instances observe.
    pub observation: Observation,
    /// The scenarios.
    pub scenarios: Vec<Scenario>,
    /// Scenario of each instance's first episode.
    pub scenario_of: Vec<u32>,
    /// After each episode an instance moves on by this many scenarios (mod their count), so
    /// that N instances cycle through more than N scenarios; 0 keeps each on its own.
    pub scenario_stride: u32,
    /// Each episode starts at its scenario's start plus U(−start_noise, start_noise) per joint
    /// (rad; 0 = the exact start), drawn from (`noise_seed`, instance, episode).
    pub start_noise: f64,
    /// Seed of the start noise.
    pub noise_seed: u64,
}

impl EnvSetup {
    /// The config's environment over the problem's scenarios (`num_envs` instances, as
    /// [`EnvSetup::with_instances`] puts them): what [`crate::run::Run::resolve`] derives once.
    pub fn new(config: &Config, problem: &Problem, num_envs: usize) -> EnvSetup {
        EnvSetup {
            reward: problem.reward.clone(),
            step_size: config.env.step_size,
            action_limit: 1.0,
            shield_margin: config.env.shield_margin,
            shield: config.env.shield,
            max_steps: config.env.max_episode_steps as u32,
            distance_cap: config.env.distance_cap,
            observation: config.env.observation,
            scenario_of: Vec::new(),
            scenario_stride: 0,
            scenarios: problem.scenarios.clone(),
            start_noise: config.env.start_noise,
            noise_seed: config.run.seed,
        }
        .with_instances(num_envs)
    }

    /// `num_envs` instances over the same scenarios: instance i starts on scenario i mod
    /// count, and with more scenarios than instances, each episode of an instance plays the
    /// scenario `num_envs` on from its last one, so that every scenario is played in turn.
    pub fn with_instances(self, num_envs: usize) -> EnvSetup {
        let count = self.scenarios.len() as u32;
        EnvSetup {
            scenario_of: (0..num_envs as u32).map(|i| i % count).collect(),
            scenario_stride: if count as usize > num_envs {
                num_envs as u32
            } else {
                0
            },
            ..self
        }
    }

    /// `members` groups of these instances (a batched run's): every member plays what it
    /// would play alone.
    pub fn for_members(&self, members: usize) -> EnvSetup {
        EnvSetup {
            scenario_of: self.scenario_of.repeat(members),
            ..self.clone()
        }
    }

    /// One instance per scenario of `scenarios` (the same arm, reward, limits and settings):
    /// a plan's replay, corrective demonstrations.
    pub fn on(&self, scenarios: Vec<Scenario>) -> EnvSetup {
        EnvSetup {
            reward: self.reward.clone(),
            scenario_of: (0..scenarios.len() as u32).collect(),
            scenario_stride: 0,
            scenarios,
            step_size: self.step_size,
            action_limit: self.action_limit,
            shield_margin: self.shield_margin,
            shield: self.shield,
            max_steps: self.max_steps,
            distance_cap: self.distance_cap,
            observation: self.observation,
            start_noise: self.start_noise,
            noise_seed: self.noise_seed,
        }
    }

    /// The scenario an instance plays after one on `scenario` (see
    /// [`EnvSetup::scenario_stride`]); the env kernel does the same.
    pub fn next_scenario(&self, scenario: u32) -> u32 {
        if self.scenario_stride == 0 {
            scenario
        } else {
            (scenario + self.scenario_stride) % self.scenarios.len() as u32
        }
    }

    /// Where episode `episode` of instance `i` starts when it plays `scenario`: the scenario's
    /// start, plus the start noise (a pure function of the seed, the instance and the
    /// episode, so a resumed run draws the same starts).
    pub fn start_of(&self, i: usize, scenario: u32, episode: u64) -> [f64; JOINTS] {
        let s = &self.scenarios[scenario as usize];
        if self.start_noise == 0.0 {
            return s.start;
        }
        use rand::{Rng, SeedableRng};
        let key = self.noise_seed
            ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
            ^ episode.wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
            ^ 0x57A2_7000;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(key);
        let r = self.start_noise;
        std::array::from_fn(|j| s.start[j] + rng.random_range(-r..=r))
    }

    /// The first observation of episode `episode` of instance `i`, on `scenario` (see
    /// [`EnvSetup::start_of`]).
    pub fn reset_obs_of(&self, i: usize, scenario: u32, episode: u64) -> Vec<f64> {
        let s = &self.scenarios[scenario as usize];
        if self.start_noise == 0.0 {
            return self.reset_obs(s);
        }
        let mut from = s.clone();
        from.start = self.start_of(i, scenario, episode);
        self.reset_obs(&from)
    }

    /// Instances.
    pub fn num_envs(&self) -> usize {
        self.scenario_of.len()
    }

    /// The capped per-link distances at configuration `q` in scenario `s`.
    pub fn distances(&self, s: &Scenario, q: &[f64; JOINTS]) -> [f64; JOINTS] {
        let r = &self.reward;
        let c = link_clearance(
            &r.robot.joint_points(q),
            &s.wires,
            r.link_radius,
            r.safety_margin,
        );
        c.distance.map(|d| d.min(self.distance_cap))
    }

    /// Values per observation.
    pub fn obs_width(&self) -> usize {
        self.observation.width()
    }

    /// The first observation of an episode of scenario `s`: `[q_s, q_s, q_g, d_s, d_s]` (and
    /// the wire vectors at `q_s`).
    pub fn reset_obs(&self, s: &Scenario) -> Vec<f64> {
        let d = self.distances(s, &s.start);
        let mut o = vec![0.0; self.obs_width()];
        self.observe(s, &s.start, &s.start, &d, &d, &mut o);
        o
    }

    /// Writes into `out` (the observation's width) the observation at `q` of scenario `s`
    /// after a step from `q_l`: `[q, q_l, q_g, d, d_l]` with the capped distances `d` at `q`
    /// and `d_l` at `q_l`, then, when extended, the capped wire vectors at `q` (and, with the
    /// gradient observation, the margin gradient at `q`).
    pub fn observe(
        &self,
        s: &Scenario,
        q: &[f64; JOINTS],
        q_l: &[f64; JOINTS],
        d: &[f64; JOINTS],
        d_l: &[f64; JOINTS],
        out: &mut [f64],
    ) {
        assert_eq!(out.len(), self.obs_width(), "an observation's width");
        for j in 0..JOINTS {
            out[j] = q[j];
            out[JOINTS + j] = q_l[j];
            out[2 * JOINTS + j] = s.goal[j];
            out[3 * JOINTS + j] = d[j];
            out[4 * JOINTS + j] = d_l[j];
        }
        if self.observation.has_wire_vectors() {
            let r = &self.reward;
            let kinematics = r.robot.kinematics(q);
            let v = link_wire_vectors(
                &kinematics.points,
                &s.wires,
                r.link_radius,
                r.safety_margin,
                self.distance_cap,
            );
            for (j, v) in v.iter().enumerate() {
                out[OBS + 3 * j..OBS + 3 * j + 3].copy_from_slice(v.as_slice());
            }
            if self.observation == Observation::Gradient {
                let g = margin_gradient(&kinematics, &s.wires, r.link_radius, r.safety_margin);
                out[OBS + WIRE_VECTORS..].copy_from_slice(&g);
            }
        }
    }
}
