//! The rayon CPU path: the model's batched twins of the kernels, in any precision. `f32` is the
//! baseline the benches set beside each kernel (the same work, same precision, on the CPU).

use crate::model::DIMS;
use crate::model::{
    evaluate_fitness, link_clearance, Clearance, FitnessParams, FitnessResult, Real, Robot, Wire,
    JOINTS, V3,
};
use rayon::prelude::*;

/// Joint origins of every configuration (twin of the `fk` kernel).
pub fn fk_batch<T: Real + Send + Sync>(
    robot: &Robot,
    q: &[[T; JOINTS]],
) -> Vec<[V3<T>; JOINTS + 1]> {
    q.par_iter().map(|q| robot.joint_points(q)).collect()
}

/// Clearance of every configuration's links against `wires` (twin of the `clearance` kernel).
pub fn clearance_batch<T: Real + Send + Sync>(
    points: &[[V3<T>; JOINTS + 1]],
    wires: &[Wire],
    link_radius: f64,
    safety: f64,
) -> Vec<Clearance<T>> {
    points
        .par_iter()
        .map(|p| link_clearance(p, wires, link_radius, safety))
        .collect()
}

/// Fitness of every particle in its scenario (twin of the `sextic_fitness` kernel).
pub fn fitness_batch<T: Real + Send + Sync>(
    scenarios: &[FitnessParams],
    x: &[[T; DIMS]],
    scenario_of: &[u32],
) -> Vec<FitnessResult<T>> {
    x.par_iter()
        .zip(scenario_of)
        .map(|(x, &s)| evaluate_fitness(&scenarios[s as usize], x))
        .collect()
}
