//! A path as a sextic: its waypoints, and a sextic fitted through a path.

use super::*;

/// Waypoints of the sextic plan `x`, from q_s to exactly q_g, at most `step` apart on every
/// joint: walks a fine time grid (fine enough that one grid step moves no joint by more than
/// a quarter of `step`) and keeps the last grid point still within `step` of the previous
/// waypoint.
pub fn sextic_waypoints(p: &FitnessParams, x: &[f64; DIMS], step: f64) -> Vec<[f64; JOINTS]> {
    // The grid: refined until its largest joint increment is at most step / 4.
    let mut n = 256;
    loop {
        let (_, q) = crate::plan::swarm::sample_plan_joints(p, x, n + 1);
        let largest = q
            .windows(2)
            .flat_map(|w| (0..JOINTS).map(move |j| (w[1][j] - w[0][j]).abs()))
            .fold(0.0, f64::max);
        if largest <= 0.25 * step || n >= 1 << 20 {
            return crate::plan::swarm::walk(&q, &p.goal, step);
        }
        n = ((n as f64 * (largest / (0.2 * step))).ceil() as usize).min(1 << 20);
    }
}

/// A decision vector whose sextic follows `path` (a joint path from the start towards the
/// goal) as closely as least squares allows: the path's arc-length fraction ℓ_k is placed at
/// the time where the quintic progress `10s³ − 15s⁴ + 6s⁵` reaches it, and per joint the
/// free coefficient a6 is the least-squares fit of the residual (θ is linear in a6), for
/// the duration of the spec's box with the smallest residual among its ends and middle; then
/// clamped to the box.
pub fn fit_sextic(
    p: &FitnessParams,
    spec: &crate::pso::PsoSpec,
    path: &[[f64; JOINTS]],
) -> [f32; DIMS] {
    let mut arc = vec![0.0];
    for w in path.windows(2) {
        let d = (0..JOINTS)
            .map(|j| (w[1][j] - w[0][j]).powi(2))
            .sum::<f64>()
            .sqrt();
        arc.push(arc.last().expect("non-empty") + d);
    }
    let total = arc.last().copied().unwrap_or(0.0).max(1e-12);
    let progress = |l: f64| {
        let (mut lo, mut hi) = (0.0f64, 1.0f64);
        for _ in 0..40 {
            let m = 0.5 * (lo + hi);
            if m * m * m * (10.0 - 15.0 * m + 6.0 * m * m) < l {
                lo = m;
            } else {
                hi = m;
            }
        }
        0.5 * (lo + hi)
    };
    let s: Vec<f64> = arc.iter().map(|a| progress(a / total)).collect();
    let bcs = p.boundaries();
    let (t_lo, t_hi) = (spec.lo[JOINTS] as f64, spec.hi[JOINTS] as f64);
    let mut best = ([0f32; DIMS], f64::INFINITY);
    for duration in [t_lo, 0.5 * (t_lo + t_hi), t_hi] {
        let mut x = [0f32; DIMS];
        x[JOINTS] = duration as f32;
        let mut residual = 0.0;
        for j in 0..JOINTS {
            let base = Sextic::new(&bcs[j], 0.0, duration);
            let unit = Sextic::new(&bcs[j], 1.0, duration);
            let (mut num, mut den) = (0.0, 0.0);
            for (k, q) in path.iter().enumerate() {
                let t = s[k] * duration;
                let b = base.theta(t);
                let g = unit.theta(t) - b;
                num += g * (q[j] - b);
                den += g * g;
            }
            let a6 = if den > 0.0 { num / den } else { 0.0 };
            let a6 = a6.clamp(spec.lo[j] as f64, spec.hi[j] as f64);
            x[j] = a6 as f32;
            let fitted = Sextic::new(&bcs[j], a6, duration);
            residual += path
                .iter()
                .zip(&s)
                .map(|(q, &sk)| (fitted.theta(sk * duration) - q[j]).powi(2))
                .sum::<f64>();
        }
        if residual < best.1 {
            best = (x, residual);
        }
    }
    best.0
}
