//! The CPU twin of `shaders/env.wgsl`: rayon over the float64 model, the same step, reward,
//! termination and auto-reset.

use super::{EnvSetup, EnvState, Episode, Outcome, Rows, StepBatch, VecEnv};
use crate::config::Shield;
use crate::error::InputError;
use crate::model::{shield, shield_all, step_reward, tightest_margin, RewardKind, JOINTS};
use rayon::prelude::*;

/// Environment instances on the CPU, state in float64.
pub struct CpuEnv {
    setup: EnvSetup,
    obs: Rows<f64>,
    steps: Vec<u32>,
    returns: Vec<f64>,
    episodes: Vec<u64>,
    /// The scenario of each instance's episode in flight.
    scenario: Vec<u32>,
}

impl CpuEnv {
    /// All instances at their scenario's start.
    pub fn new(setup: EnvSetup) -> CpuEnv {
        let n = setup.num_envs();
        let mut env = CpuEnv {
            obs: Rows::filled(n, setup.obs_width(), 0.0),
            steps: vec![0; n],
            returns: vec![0.0; n],
            episodes: vec![0; n],
            scenario: setup.scenario_of.clone(),
            setup,
        };
        env.reset();
        env
    }

    /// The float64 observations.
    pub fn observations_f64(&self) -> &Rows<f64> {
        &self.obs
    }

    /// The scenario of each instance's episode in flight.
    pub fn scenarios(&self) -> &[u32] {
        &self.scenario
    }
}

struct One {
    next: Vec<f64>,
    obs: Vec<f64>,
    reward: f64,
    kind: RewardKind,
    terminated: bool,
    truncated: bool,
    episode: Option<Episode>,
    steps: u32,
    ret: f64,
    scenario: u32,
}

impl VecEnv for CpuEnv {
    fn num_envs(&self) -> usize {
        self.obs.len()
    }

    fn reset(&mut self) {
        let s = &self.setup;
        self.scenario.clone_from(&s.scenario_of);
        for i in 0..s.num_envs() {
            let o = s.reset_obs_of(i, self.scenario[i], self.episodes[i]);
            self.obs[i].copy_from_slice(&o);
        }
        self.steps.fill(0);
        self.returns.fill(0.0);
    }

    fn observations(&mut self) -> Rows<f32> {
        self.obs.map(|x| x as f32)
    }

    fn obs_width(&self) -> usize {
        self.setup.obs_width()
    }

    fn step(&mut self, actions: &[[f32; JOINTS]]) -> StepBatch {
        assert_eq!(actions.len(), self.obs.len(), "one action per instance");
        let s = &self.setup;
        let results: Vec<One> = self
            .obs
            .as_flat()
            .par_chunks_exact(self.obs.width())
            .zip(actions)
            .zip(self.steps.par_iter().zip(self.returns.par_iter()))
            .zip(self.episodes.par_iter().zip(self.scenario.par_iter()))
            .enumerate()
            .map(|(i, (((obs, a), (&steps, &ret)), (&episode, &scenario)))| {
                let sc = &s.scenarios[scenario as usize];
                let q_l: [f64; JOINTS] = std::array::from_fn(|j| obs[j]);
                // eq. 12, the action clipped to the action space (and through the shield).
                let mut dq: [f64; JOINTS] = std::array::from_fn(|j| {
                    s.step_size * (a[j] as f64).clamp(-s.action_limit, s.action_limit)
                });
                let raw = dq;
                if s.shield_margin > 0.0 {
                    let r = &s.reward;
                    let limit = s.step_size * s.action_limit;
                    dq = match s.shield {
                        Shield::Tightest => {
                            let kinematics = r.robot.kinematics(&q_l);
                            let (m, g) = tightest_margin(
                                &kinematics,
                                &sc.wires,
                                r.link_radius,
                                r.safety_margin,
                            );
                            shield(m, &g, dq, s.shield_margin, limit)
                        }
                        Shield::All => shield_all(r, &q_l, &sc.wires, dq, s.shield_margin, limit),
                    };
                }
                let q: [f64; JOINTS] = std::array::from_fn(|j| q_l[j] + dq[j]);
                let mut out = step_reward(&s.reward, &q_l, &q, &sc.goal, &sc.wires);
                let penalty = s.reward.terms.shield_penalty;
                if penalty > 0.0 && out.kind == RewardKind::None {
                    let moved = (0..JOINTS).map(|j| (dq[j] - raw[j]).powi(2)).sum::<f64>();
                    out.reward -= penalty * moved.sqrt() / s.step_size;
                }
                let d = out.distance.map(|d| d.min(s.distance_cap));
                let d_l: [f64; JOINTS] = std::array::from_fn(|j| obs[3 * JOINTS + j]);
                let mut next = vec![0.0; obs.len()];
                s.observe(sc, &q, &q_l, &d, &d_l, &mut next);
                let (steps, ret) = (steps + 1, ret + out.reward);
                let truncated = !out.terminated && steps >= s.max_steps;
                let done = out.terminated || truncated;
                // The next episode plays the next scenario in turn (the kernel does the same).
                let scenario = if done {
                    s.next_scenario(scenario)
                } else {
                    scenario
                };
                One {
                    obs: if done {
                        s.reset_obs_of(i, scenario, episode + 1)
                    } else {
                        next.clone()
                    },
                    next,
                    scenario,
                    reward: out.reward,
                    kind: out.kind,
                    terminated: out.terminated,
                    truncated,
                    episode: done.then_some(Episode {
                        ret: ret as f32,
                        length: steps,
                        outcome: Outcome::of_last_step(out.kind),
                    }),
                    steps: if done { 0 } else { steps },
                    ret: if done { 0.0 } else { ret },
                }
            })
            .collect();
        let w = self.obs.width();
        let n = results.len();
        let (mut next_obs, mut obs) = (Vec::with_capacity(n * w), Vec::with_capacity(n * w));
        let (mut reward, mut kind) = (Vec::with_capacity(n), Vec::with_capacity(n));
        let (mut terminated, mut truncated) = (Vec::with_capacity(n), Vec::with_capacity(n));
        let mut episode = Vec::with_capacity(n);
        for (i, r) in results.into_iter().enumerate() {
            self.obs[i].copy_from_slice(&r.obs);
            self.steps[i] = r.steps;
            self.returns[i] = r.ret;
            self.scenario[i] = r.scenario;
            if r.episode.is_some() {
                self.episodes[i] += 1;
            }
            next_obs.extend(r.next.iter().map(|&x| x as f32));
            obs.extend(r.obs.iter().map(|&x| x as f32));
            reward.push(r.reward as f32);
            kind.push(r.kind);
            terminated.push(r.terminated);
            truncated.push(r.truncated);
            episode.push(r.episode);
        }
        StepBatch {
            next_obs: Rows::from_flat(w, next_obs),
            obs: Rows::from_flat(w, obs),
            reward,
            kind,
            terminated,
            truncated,
            episode,
        }
    }

    fn save_state(&mut self) -> EnvState {
        EnvState {
            obs: self.obs.as_flat().to_vec(),
            steps: self.steps.clone(),
            returns: self.returns.clone(),
            episodes: self.episodes.clone(),
            demo_started: Vec::new(),
            scenarios: self.scenario.clone(),
        }
    }

    fn restore_state(&mut self, state: &EnvState) -> Result<(), InputError> {
        state.check(self.obs.len(), self.setup.observation)?;
        self.obs = Rows::from_flat(self.obs.width(), state.obs.clone());
        self.steps.clone_from(&state.steps);
        self.returns.clone_from(&state.returns);
        self.episodes = if state.episodes.len() == self.obs.len() {
            state.episodes.clone()
        } else {
            vec![0; self.obs.len()]
        };
        self.scenario = state.scenarios_or(&self.setup)?;
        Ok(())
    }

    fn start_from(&mut self, i: usize, obs: &[f64]) -> Result<(), InputError> {
        assert!(i < self.obs.len(), "instance {i} of {}", self.obs.len());
        self.obs[i].copy_from_slice(obs);
        self.steps[i] = 0;
        self.returns[i] = 0.0;
        Ok(())
    }

    fn backend(&self) -> String {
        format!(
            "cpu (rayon, {} threads, float64)",
            rayon::current_num_threads()
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use rand::{Rng, SeedableRng};

    #[test]
    fn the_shield_penalty_charges_each_ordinary_step_the_action_the_shield_changed() {
        let setup = |penalty: f64| {
            let sets = [
                "scenario.count=32".to_string(),
                "scenario.distribution=random".to_string(),
                "env.shield_margin=1".to_string(),
                "env.shield=all".to_string(),
                format!("reward.shield_penalty={penalty}"),
            ];
            let run = crate::run::Run::resolve(Config::load(None, &sets).unwrap()).unwrap();
            run.env.with_instances(256)
        };
        let (s, lambda) = (setup(0.0), 2.5);
        let (mut plain, mut charged) = (CpuEnv::new(s.clone()), CpuEnv::new(setup(lambda)));
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut corrected = 0;
        for _ in 0..60 {
            let actions: Vec<[f32; JOINTS]> = (0..256)
                .map(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.0f32)))
                .collect();
            let q_l = plain.observations_f64().clone();
            let (a, b) = (plain.step(&actions), charged.step(&actions));
            assert_eq!(a.next_obs, b.next_obs, "the penalty changes no state");
            for i in 0..256 {
                let moved: f64 = (0..JOINTS)
                    .map(|j| {
                        let raw = s.step_size * actions[i][j] as f64;
                        (a.next_obs[i][j] as f64 - q_l[i][j] - raw).powi(2)
                    })
                    .sum::<f64>()
                    .sqrt();
                let want = if a.kind[i] == RewardKind::None {
                    lambda * moved / s.step_size
                } else {
                    0.0
                };
                let got = (a.reward[i] - b.reward[i]) as f64;
                assert!(
                    (got - want).abs() < 1e-3 * (1.0 + want),
                    "{i}: {got} vs {want}"
                );
                corrected += usize::from(want > 1e-3);
            }
        }
        assert!(corrected > 100, "{corrected} charged steps");
    }
}
