//! What a validated config derives: the model objects and parameters, D1's rows per minibatch.

use super::Config;
use crate::model::{self, Robot, Wire, JOINTS};

impl Config {
    /// D1 rows in every P-SAC minibatch: round(psac.demo_ratio · sac.batch_size).
    pub fn demo_rows(&self) -> usize {
        (self.psac.demo_ratio * self.sac.batch_size as f64).round() as usize
    }

    /// The arm as a model object (call after validation).
    pub fn robot_model(&self) -> Robot {
        Robot {
            dh: self
                .robot
                .dh
                .as_slice()
                .try_into()
                .expect("validated: 6 DH rows"),
        }
    }

    /// The wires with their radii resolved.
    pub fn wires(&self) -> Vec<Wire> {
        self.scenario
            .wires
            .iter()
            .map(|w| Wire {
                from: w.from,
                to: w.to,
                radius: w.radius.unwrap_or(self.scenario.wire_radius),
            })
            .collect()
    }

    /// Start configuration as an array (call after validation).
    pub fn start(&self) -> [f64; JOINTS] {
        joints(&self.scenario.start)
    }

    /// Goal configuration as an array (call after validation).
    pub fn goal(&self) -> [f64; JOINTS] {
        joints(&self.scenario.goal)
    }

    /// Fitness parameters of the configured scenario (call after validation).
    pub fn fitness_params(&self) -> model::FitnessParams {
        let t = &self.trajectory;
        model::FitnessParams {
            robot: self.robot_model(),
            link_radius: self.robot.link_radius,
            safety_margin: self.scenario.safety_margin,
            start: self.start(),
            goal: self.goal(),
            end_derivatives: std::array::from_fn(|i| {
                [
                    t.start_velocity[i],
                    t.start_acceleration[i],
                    t.goal_velocity[i],
                    t.goal_acceleration[i],
                ]
            }),
            wires: self.wires(),
            samples: self.pso.samples,
            eta_joint: self.pso.eta1,
            eta_path: self.pso.eta2,
            penalty: self.pso.penalty,
        }
    }

    /// Reward parameters (call after validation).
    pub fn reward_params(&self) -> model::RewardParams {
        let e = &self.env;
        model::RewardParams {
            robot: self.robot_model(),
            q_min: joints(&self.robot.q_min),
            q_max: joints(&self.robot.q_max),
            link_radius: self.robot.link_radius,
            safety_margin: self.scenario.safety_margin,
            success_tolerance: e.success_tolerance,
            terms: self.reward.clone(),
        }
    }
}

fn joints(v: &[f64]) -> [f64; JOINTS] {
    v.try_into().expect("validated: 6 joint values")
}
