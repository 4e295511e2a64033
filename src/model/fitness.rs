//! PSO fitness of a sextic decision vector (SPEC §4, eq. 10).
//!
//! Conventions: the decision vector is `x = (a_6^1 … a_6^6, T)`. Each joint follows the sextic
//! from `q_s` to `q_g` with the configured end velocities and accelerations. The trajectory is
//! sampled at `K` times `t_k = T·k/(K−1)` (both ends included). With
//! `Δθ_i = Σ_k |θ_i(t_{k+1}) − θ_i(t_k)|` and `ΔL = Σ_k ‖p_6(t_{k+1}) − p_6(t_k)‖`,
//! `f = −f_ob / (η_1 Σ_i Δθ_i + η_2 ΔL)`, minimised; `f_ob = 0` when any link touches any wire
//! at any sample, and then `f = 0` (never −0). The optional graded penalty (off with
//! `penalty = 0`) adds `penalty · max(0, −min_clearance)` so colliding particles still see a
//! slope; the paper's form is the default.

use super::{link_clearance, Boundary, Real, Robot, Sextic, Wire, JOINTS};

/// Everything the fitness needs besides the decision vector.
#[derive(Debug, Clone, PartialEq)]
pub struct FitnessParams {
    /// The arm.
    pub robot: Robot,
    /// Link capsule radius r_L (cm).
    pub link_radius: f64,
    /// Safety margin r_safe (cm).
    pub safety_margin: f64,
    /// Start configuration q_s (rad).
    pub start: [f64; JOINTS],
    /// Goal configuration q_g (rad).
    pub goal: [f64; JOINTS],
    /// End velocities and accelerations: (θ̇(0), θ̈(0), θ̇(T), θ̈(T)) per joint.
    pub end_derivatives: [[f64; 4]; JOINTS],
    /// Obstacles.
    pub wires: Vec<Wire>,
    /// Number of samples K (≥ 2).
    pub samples: usize,
    /// η_1: weight of the joint-space path length (per rad).
    pub eta_joint: f64,
    /// η_2: weight of the end-effector path length (per cm).
    pub eta_path: f64,
    /// Graded-penalty weight (per cm of penetration); 0 is the paper's eq. 10.
    pub penalty: f64,
}

impl FitnessParams {
    /// Per-joint boundary conditions of the trajectory.
    pub fn boundaries(&self) -> [Boundary; JOINTS] {
        std::array::from_fn(|i| {
            let [v0, acc0, vt, acct] = self.end_derivatives[i];
            Boundary {
                theta0: self.start[i],
                dtheta0: v0,
                ddtheta0: acc0,
                theta_t: self.goal[i],
                dtheta_t: vt,
                ddtheta_t: acct,
            }
        })
    }
}

/// The fitness of one decision vector, with its parts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitnessResult<T: Real> {
    /// 1 when every sample is collision-free, else 0.
    pub f_ob: u32,
    /// Δθ_i per joint (rad).
    pub dtheta: [T; JOINTS],
    /// Σ_i Δθ_i (rad).
    pub sum_dtheta: T,
    /// ΔL, the end-effector path length (cm).
    pub path_length: T,
    /// f (eq. 10, plus the graded penalty when enabled).
    pub f: T,
    /// Minimum over samples, links and wires of `distance − (r_L + r_w + r_safe)`; +∞ without
    /// wires.
    pub min_clearance: T,
}

/// Evaluates eq. 10 for `x = (a_6^1..a_6^6, T)`; `T` must be positive and `samples ≥ 2`.
pub fn evaluate_fitness<T: Real>(p: &FitnessParams, x: &[T; JOINTS + 1]) -> FitnessResult<T> {
    let duration = x[JOINTS];
    let bcs = p.boundaries();
    let sextics: [Sextic<T>; JOINTS] =
        std::array::from_fn(|i| Sextic::new(&bcs[i], x[i], duration));
    let mut dtheta = [T::zero(); JOINTS];
    let mut path_length = T::zero();
    let mut min_clearance = T::lit(f64::INFINITY);
    let mut f_ob = 1;
    let mut prev_q = [T::zero(); JOINTS];
    let mut prev_p6 = super::V3::<T>::zeros();
    for k in 0..p.samples {
        let t = sextics[0].sample_time(k, p.samples);
        let q: [T; JOINTS] = std::array::from_fn(|i| sextics[i].theta(t));
        let points = p.robot.joint_points(&q);
        let c = link_clearance(&points, &p.wires, p.link_radius, p.safety_margin);
        f_ob &= c.f_ob;
        min_clearance = min_clearance.min(c.min_margin());
        if k > 0 {
            for i in 0..JOINTS {
                dtheta[i] += (q[i] - prev_q[i]).abs();
            }
            path_length += (points[JOINTS] - prev_p6).norm();
        }
        prev_q = q;
        prev_p6 = points[JOINTS];
    }
    let sum_dtheta = dtheta.iter().fold(T::zero(), |s, &d| s + d);
    let cost = T::lit(p.eta_joint) * sum_dtheta + T::lit(p.eta_path) * path_length;
    // eq. 10: f = −f_ob / (η1 ΣΔθ + η2 ΔL); a colliding path scores exactly 0.
    let mut f = if f_ob == 1 {
        -T::one() / cost
    } else {
        T::zero()
    };
    if p.penalty > 0.0 && min_clearance < T::zero() {
        f += T::lit(p.penalty) * (-min_clearance);
    }
    FitnessResult {
        f_ob,
        dtheta,
        sum_dtheta,
        path_length,
        f,
        min_clearance,
    }
}
