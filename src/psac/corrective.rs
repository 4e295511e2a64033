//! Corrective demonstrations (DART-style): episodes started from perturbed waypoints of a
//! plan that steer back onto it, kept only when they succeed.

use super::dataset::{standard_normal, HostTransitions};
use crate::env::drive::{drive, Observed};
use crate::env::{cpu::CpuEnv, Outcome};
use crate::model::JOINTS;
use crate::run::Run;
use rand::SeedableRng;
use std::ops::ControlFlow;

/// One corrective demonstration (DART-style): an episode started at a perturbed waypoint.
#[derive(Debug, Clone)]
pub struct Corrective {
    /// The waypoint it started from.
    pub waypoint: usize,
    /// Its start.
    pub start: [f64; JOINTS],
    /// Its transitions (the env's own step and reward).
    pub transitions: HostTransitions,
    /// How it ended (`Timeout`: not within the step limit).
    pub outcome: Outcome,
}

/// The action that steers from `q` toward waypoint `target` of a plan: each joint's
/// increment over α_s, clipped to ±`limit`.
pub fn steer(q: &[f64; JOINTS], target: &[f64; JOINTS], alpha: f64, limit: f64) -> [f32; JOINTS] {
    std::array::from_fn(|j| ((target[j] - q[j]) / alpha).clamp(-limit, limit) as f32)
}

/// The index of the waypoint at or after `from` nearest to `q` (Euclidean, joint space).
pub fn nearest_waypoint(waypoints: &[[f64; JOINTS]], q: &[f64; JOINTS], from: usize) -> usize {
    let d2 = |w: &[f64; JOINTS]| (0..JOINTS).map(|j| (w[j] - q[j]).powi(2)).sum::<f64>();
    (from..waypoints.len())
        .min_by(|&a, &b| d2(&waypoints[a]).total_cmp(&d2(&waypoints[b])))
        .unwrap_or(from)
}

/// Corrective demonstrations around the plan `waypoints` of scenario `scenario`: `count`
/// starts per waypoint (all but the goal), each the waypoint plus N(0, scale²) per joint;
/// from each, every step aims with [`steer`] at the waypoint after the nearest one ahead
/// ([`nearest_waypoint`], the goal once the plan is over), for at most the plan's length
/// plus 100 steps, until the episode ends. All
/// episodes run as one batched CPU env. Returns every episode (kept or not).
pub fn corrective_demos(
    run: &Run,
    scenario: usize,
    waypoints: &[[f64; JOINTS]],
    count: usize,
    scale: f64,
    seed: u64,
) -> Vec<Corrective> {
    let n_w = waypoints.len();
    if count == 0 || n_w < 2 || scale <= 0.0 {
        return Vec::new();
    }
    let base = &run.problem.scenarios[scenario % run.problem.scenarios.len()];
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut origin = Vec::new();
    let mut scenarios = Vec::new();
    for (w, point) in waypoints[..n_w - 1].iter().enumerate() {
        for _ in 0..count {
            let start: [f64; JOINTS] =
                std::array::from_fn(|j| point[j] + scale * standard_normal(&mut rng));
            origin.push((w, start));
            let mut sc = base.clone();
            sc.start = start;
            scenarios.push(sc);
        }
    }
    let n = scenarios.len();
    let mut setup = run.env.on(scenarios);
    setup.max_steps = u32::MAX;
    let alpha = setup.step_size;
    let limit = run.config.psac.demo_action_max;
    let mut env = CpuEnv::new(setup);
    let mut out: Vec<Corrective> = origin
        .iter()
        .map(|&(waypoint, start)| Corrective {
            waypoint,
            start,
            transitions: HostTransitions::new(run.env.obs_width()),
            outcome: Outcome::Timeout,
        })
        .collect();
    let mut live = vec![true; n];
    // The plan point each episode tracks: never behind the last one, so labels depend on the
    // state alone (the nearest waypoint ahead), not on the time since the perturbation.
    let mut along = vec![0usize; n];
    let act = |env: &CpuEnv, _: &Observed| -> Vec<[f32; JOINTS]> {
        let q = env.observations_f64();
        (0..n)
            .map(|i| {
                let qi: [f64; JOINTS] = std::array::from_fn(|j| q[i][j]);
                along[i] = nearest_waypoint(waypoints, &qi, along[i]);
                let target = waypoints[(along[i] + 1).min(n_w - 1)];
                steer(&qi, &target, alpha, limit)
            })
            .collect()
    };
    drive(&mut env, n_w + 100, act, |t| {
        for i in 0..n {
            if !live[i] {
                continue;
            }
            out[i].transitions.push(t, i);
            if let Some(e) = t.step.episode[i] {
                out[i].outcome = e.outcome;
                live[i] = false;
            }
        }
        if live.iter().any(|&l| l) {
            ControlFlow::Continue(())
        } else {
            ControlFlow::Break(())
        }
    });
    out
}
