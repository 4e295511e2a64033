//! The resolved problem: what a validated config describes, derived once. The arm, the run's
//! scenarios (drawn once from `[scenario]`), the reward and the fitness parameters. Every
//! consumer (the environments, the swarms, P-SAC's planning, evaluation) takes a [`Problem`]
//! instead of re-deriving scenarios from the config, so planning N scenarios costs O(N).

pub mod scenario;

use crate::config::Config;
use crate::error::InputError;
use crate::model::{FitnessParams, RewardParams, Robot};
use crate::problem::scenario::{scenarios, Scenario};

/// A config's problem, resolved: see the module doc.
#[derive(Debug, Clone)]
pub struct Problem {
    /// The arm.
    pub robot: Robot,
    /// `scenario.count` scenarios.
    pub scenarios: Vec<Scenario>,
    /// Draws rejected because start or goal touched a wire (random distribution only).
    pub rejections: usize,
    /// The environment's reward constants, limits and radii.
    pub reward: RewardParams,
    /// The fitness of the configured scenario (trajectory and fitness settings); a scenario's
    /// own is [`Problem::fitness_for`].
    pub fitness: FitnessParams,
}

impl Problem {
    /// Resolves a validated `config`: draws (or repeats) its scenarios once.
    pub fn resolve(config: &Config) -> Result<Problem, InputError> {
        let batch = scenarios(config)?;
        Ok(Problem {
            robot: config.robot_model(),
            scenarios: batch.list,
            rejections: batch.rejections,
            reward: config.reward_params(),
            fitness: config.fitness_params(),
        })
    }

    /// Fitness parameters of scenario `s` (the config's trajectory and fitness settings).
    pub fn fitness_for(&self, s: &Scenario) -> FitnessParams {
        FitnessParams {
            start: s.start,
            goal: s.goal,
            wires: s.wires.clone(),
            ..self.fitness.clone()
        }
    }
}
