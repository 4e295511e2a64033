//! A run, resolved once: everything the core modules derive from a validated config, made in
//! one place ([`Run::resolve`]) and passed down as typed pieces. The problem (the arm, the
//! scenarios drawn once, the reward and fitness), the base environment, the swarm spec, the
//! learner's shape and member. The environment, the swarms, P-SAC's pre-fill, the trainer,
//! evaluation and the planner take a [`Run`] (or one of its pieces) and never go back to the
//! config for what it derives; the config itself rides along as what the run saves beside its
//! outputs (`config.toml`, the checkpoint) and for its plain settings (budgets, schedules,
//! paths).

use crate::config::Config;
use crate::env::EnvSetup;
use crate::error::InputError;
use crate::problem::Problem;
use crate::pso::{PsoSpec, SwarmProblem};
use crate::sac::config::{member, online_guide, replay_capacity, sac_shape};
use crate::sac::{Guide, Member, SacShape};

/// A validated config, resolved: see the module doc.
#[derive(Debug, Clone)]
pub struct Run {
    /// The resolved config: saved with every output of the run, and read for settings that
    /// are plain values.
    pub config: Config,
    /// Its problem: the arm, the scenarios, the reward and the fitness.
    pub problem: Problem,
    /// The environment: `env.num_envs` instances over the problem's scenarios.
    pub env: EnvSetup,
    /// The swarm constants of `[pso]` and `[trajectory]`, seeded by `run.seed`.
    pub pso: PsoSpec,
    /// The clearance guard the swarms add to the safety margin (`pso.clearance_guard`).
    pub clearance_guard: f64,
    /// The learner's shape.
    pub shape: SacShape,
    /// The single learner `[sac]` describes (its seed `run.seed`).
    pub member: Member,
}

impl Run {
    /// Resolves a validated `config`: draws its scenarios once and derives every piece.
    pub fn resolve(config: Config) -> Result<Run, InputError> {
        let problem = Problem::resolve(&config)?;
        Ok(Run::of(config, problem))
    }

    /// The run of `config` over an already resolved `problem` (a planner's single scenario, a
    /// held-out draw).
    pub fn of(config: Config, problem: Problem) -> Run {
        Run {
            env: EnvSetup::new(&config, &problem, config.env.num_envs),
            pso: PsoSpec::from_config(&config),
            clearance_guard: config.pso.clearance_guard,
            shape: sac_shape(&config),
            member: member(&config),
            problem,
            config,
        }
    }

    /// The swarms of the problem's scenarios.
    pub fn swarms(&self) -> SwarmProblem {
        SwarmProblem::new(&self.problem, self.pso.clone(), self.clearance_guard)
    }

    /// The swarms of P-SAC's plan `i` (of `psac.plans`): its own seed (plan 0 keeps run.seed)
    /// and the clearance guard raised to `psac.plan_margin`.
    pub fn plan_swarms(&self, i: usize) -> SwarmProblem {
        let spec = PsoSpec {
            seed: self.pso.seed ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
            ..self.pso.clone()
        };
        let guard = self.clearance_guard.max(self.config.psac.plan_margin);
        SwarmProblem::new(&self.problem, spec, guard)
    }

    /// Replay rows per member: `sac.buffer_size`, or less when the whole run (plus a
    /// pre-filled dataset of `prefill` rows) needs less.
    pub fn replay_capacity(&self, prefill: usize) -> usize {
        replay_capacity(&self.config, prefill)
    }

    /// How an online P-SAC step uses D1 after `online_steps` env steps (per member).
    pub fn online_guide(&self, online_steps: u64) -> Guide {
        online_guide(&self.config, online_steps)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn random(sets: &[&str]) -> Run {
        let mut all = vec!["scenario.distribution=random".to_string()];
        all.extend(sets.iter().map(|s| s.to_string()));
        Run::resolve(Config::load(None, &all).unwrap()).unwrap()
    }

    #[test]
    fn plan_swarms_have_their_own_seed_and_the_plan_margin_as_guard() {
        let run = random(&[
            "scenario.count=4",
            "pso.clearance_guard=0.25",
            "psac.plan_margin=1",
        ]);
        let base = run.swarms();
        let (p0, p1) = (run.plan_swarms(0), run.plan_swarms(1));
        assert_eq!(p0.spec.seed, run.config.run.seed, "plan 0 keeps run.seed");
        assert_ne!(p1.spec.seed, p0.spec.seed);
        assert_eq!(p1.spec.population, run.pso.population);
        for k in 0..4 {
            let plain = &base.params[k];
            assert_eq!(plain.safety_margin, p0.params[k].safety_margin);
            let room = 0.5 * crate::pso::endpoint_margin(plain);
            let want = |g: f64| plain.safety_margin + g.min(room);
            assert_eq!(base.swarm_params[k].safety_margin, want(0.25));
            assert_eq!(p0.swarm_params[k].safety_margin, want(1.0));
        }
    }

    #[test]
    fn the_env_pieces_cover_the_problem_as_the_instances_ask() {
        let run = random(&["scenario.count=6", "env.num_envs=4"]);
        assert_eq!(run.env.scenario_of, vec![0, 1, 2, 3]);
        assert_eq!(run.env.scenario_stride, 4, "more scenarios than instances");
        assert_eq!(
            run.env.for_members(2).scenario_of,
            vec![0, 1, 2, 3, 0, 1, 2, 3]
        );
        let two = run.env.clone().with_instances(8);
        assert_eq!((two.scenario_of[7], two.scenario_stride), (1, 0));
        let one = run.env.on(vec![run.problem.scenarios[5].clone()]);
        assert_eq!((one.scenario_of.clone(), one.scenario_stride), (vec![0], 0));
        assert_eq!(one.scenarios[0], run.problem.scenarios[5]);
        assert_eq!(one.step_size, run.env.step_size);
    }
}
