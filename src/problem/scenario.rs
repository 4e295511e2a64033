//! The scenarios a run plans or trains on: the configured one, or draws from the seeded
//! distribution of `[scenario.random]`, infeasible draws rejected and counted. They are drawn
//! once, by `crate::problem::Problem::resolve`.

use crate::config::{Config, Distribution, StartGoal};
use crate::error::InputError;
use crate::model::{self, Wire, JOINTS};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// One planning problem: start, goal, obstacles.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// q_s (rad).
    pub start: [f64; JOINTS],
    /// q_g (rad).
    pub goal: [f64; JOINTS],
    /// Obstacles.
    pub wires: Vec<Wire>,
}

/// The run's scenarios and what it took to draw them.
#[derive(Debug, Clone)]
pub struct ScenarioBatch {
    /// `scenario.count` scenarios.
    pub list: Vec<Scenario>,
    /// Draws rejected because start or goal touched a wire (random distribution only).
    pub rejections: usize,
}

/// Why a draw was rejected, if it was: `margin` is the clearance demanded at start and goal.
fn infeasible(config: &Config, s: &Scenario, margin: f64) -> bool {
    let robot = config.robot_model();
    let (lo, hi) = (&config.robot.q_min, &config.robot.q_max);
    let inside = |q: &[f64; JOINTS]| (0..JOINTS).all(|i| q[i] > lo[i] && q[i] < hi[i]);
    if !inside(&s.start) || !inside(&s.goal) || s.start == s.goal {
        return true;
    }
    [s.start, s.goal].iter().any(|q| {
        let c = model::link_clearance(
            &robot.joint_points(q),
            &s.wires,
            config.robot.link_radius,
            config.scenario.safety_margin,
        );
        c.min_margin() < margin
    })
}

/// Draws (or repeats) the configured scenarios.
pub fn scenarios(config: &Config) -> Result<ScenarioBatch, InputError> {
    let fixed = Scenario {
        start: config.start(),
        goal: config.goal(),
        wires: config.wires(),
    };
    let n = config.scenario.count;
    if config.scenario.distribution == Distribution::Fixed {
        return Ok(ScenarioBatch {
            list: vec![fixed; n],
            rejections: 0,
        });
    }
    let r = &config.scenario.random;
    let mut rng = ChaCha8Rng::seed_from_u64(r.seed);
    let (lo, hi) = (&config.robot.q_min, &config.robot.q_max);
    let mut list = Vec::with_capacity(n);
    let mut rejections = 0;
    while list.len() < n {
        let joint = |rng: &mut ChaCha8Rng, base: &[f64; JOINTS]| -> [f64; JOINTS] {
            std::array::from_fn(|i| match r.start_goal {
                StartGoal::Around => base[i] + rng.random_range(-r.spread..=r.spread),
                StartGoal::Uniform => rng.random_range(lo[i]..hi[i]),
            })
        };
        let start = joint(&mut rng, &fixed.start);
        let goal = joint(&mut rng, &fixed.goal);
        let count = rng.random_range(r.wires_min..=r.wires_max);
        let wires = (0..count)
            .map(|_| {
                let mut p = || {
                    std::array::from_fn(|c| rng.random_range(r.wire_box_min[c]..r.wire_box_max[c]))
                };
                let (from, to) = (p(), p());
                Wire {
                    from,
                    to,
                    radius: rng.random_range(r.wire_radius_min..=r.wire_radius_max),
                }
            })
            .collect();
        let s = Scenario { start, goal, wires };
        if infeasible(config, &s, config.pso.clearance_guard) {
            rejections += 1;
            if rejections >= r.max_rejections {
                return Err(InputError::about(
                    "scenario.random",
                    format!(
                        "{rejections} draws rejected (start or goal touching a wire, or outside \
                         the limits) after {} accepted; widen the distribution or raise \
                         scenario.random.max_rejections",
                        list.len()
                    ),
                ));
            }
            continue;
        }
        list.push(s);
    }
    Ok(ScenarioBatch { list, rejections })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fixed_repeats_the_configured_scenario() {
        let c = Config::load(None, &["scenario.count=3".into()]).unwrap();
        let b = scenarios(&c).unwrap();
        assert_eq!(b.list.len(), 3);
        assert!(b
            .list
            .iter()
            .all(|s| s.start == c.start() && s.wires == c.wires()));
        assert_eq!(b.rejections, 0);
    }

    #[test]
    fn random_draws_are_feasible_seeded_and_in_range() {
        let sets = [
            "scenario.count=50".to_string(),
            "scenario.distribution=random".to_string(),
        ];
        let c = Config::load(None, &sets).unwrap();
        let a = scenarios(&c).unwrap();
        let b = scenarios(&c).unwrap();
        assert_eq!(a.list, b.list, "same seed, same scenarios");
        assert!(
            a.rejections > 0,
            "random wires hit the arm sometimes: rejections are counted"
        );
        for s in &a.list {
            assert!(!infeasible(&c, s, c.pso.clearance_guard));
            assert!((1..=3).contains(&s.wires.len()));
            for i in 0..JOINTS {
                assert!((s.start[i] - c.start()[i]).abs() <= 0.5);
            }
            for w in &s.wires {
                assert!((1.0..=4.0).contains(&w.radius));
            }
        }
        let mut other = sets.to_vec();
        other.push("scenario.random.seed=7".into());
        let d = scenarios(&Config::load(None, &other).unwrap()).unwrap();
        assert_ne!(a.list, d.list, "another seed, other scenarios");
    }

    #[test]
    fn an_impossible_distribution_is_a_clear_error() {
        // Huge wires through the whole workspace: every draw collides.
        let sets = [
            "scenario.distribution=random",
            "scenario.random.wire_radius_min=500",
            "scenario.random.wire_radius_max=600",
            "scenario.random.max_rejections=50",
        ]
        .map(String::from);
        let e = scenarios(&Config::load(None, &sets).unwrap()).unwrap_err();
        assert!(e.to_string().contains("50 draws rejected"), "{e}");
    }
}
