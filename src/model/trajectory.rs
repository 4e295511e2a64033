//! Sextic-polynomial joint trajectories (SPEC §3).
//!
//! Conventions: per joint `θ(t) = a_0 + a_1 t + … + a_6 t^6` on `0 ≤ t ≤ T`. Position, velocity
//! and acceleration are fixed at both ends ([`Boundary`]); given `a_6` and `T`, `a_0..a_5`
//! follow from those six conditions. `a_0, a_1, a_2` come from `t = 0`; with `τ = T` and the
//! residuals `h = θ_T − (a_0 + a_1 T + a_2 T² + a_6 T⁶)`, `h_v = (θ̇_T − a_1 − 2a_2 T − 6a_6 T⁵) T`,
//! `h_a = (θ̈_T − 2a_2 − 30a_6 T⁴) T²`, the scaled unknowns `b_k = a_k T^k` (k = 3, 4, 5) solve
//! `b_3 + b_4 + b_5 = h`, `3b_3 + 4b_4 + 5b_5 = h_v`, `6b_3 + 12b_4 + 20b_5 = h_a`:
//! `b_3 = 10h − 4h_v + h_a/2`, `b_4 = −15h + 7h_v − h_a`, `b_5 = 6h − 3h_v + h_a/2`.
//! (Written over `2T⁴`, `a_4` carries `14 θ̇_T T`: the paper's printed 7 is the SPEC \[fix\].)
//! With zero end velocities and accelerations this is
//! `θ(t) = θ_0 + (θ_T − θ_0)(10s³ − 15s⁴ + 6s⁵) + a_6 t³(t − T)³`, `s = t/T`.

use super::Real;

/// Length of PSO's decision vector for one trajectory: the six free sextic coefficients
/// a_6 (one per joint) and the duration T.
pub const DIMS: usize = crate::model::JOINTS + 1;

/// Position, velocity and acceleration of one joint at both ends of the trajectory.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Boundary {
    /// θ(0) (rad).
    pub theta0: f64,
    /// θ̇(0) (rad/s).
    pub dtheta0: f64,
    /// θ̈(0) (rad/s²).
    pub ddtheta0: f64,
    /// θ(T) (rad).
    pub theta_t: f64,
    /// θ̇(T) (rad/s).
    pub dtheta_t: f64,
    /// θ̈(T) (rad/s²).
    pub ddtheta_t: f64,
}

/// One joint's sextic: coefficients `a_0..a_6` and duration `T`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sextic<T: Real> {
    /// `a_0..a_6`.
    pub coeffs: [T; 7],
    /// Duration T (s).
    pub duration: T,
}

impl<T: Real> Sextic<T> {
    /// The sextic through `bc` with free coefficient `a6` and duration `duration` (> 0).
    pub fn new(bc: &Boundary, a6: T, duration: T) -> Self {
        let l = T::lit;
        let tt = duration;
        let (t2, t3) = (tt * tt, tt * tt * tt);
        let (t4, t5) = (t2 * t2, t2 * t3);
        let t6 = t3 * t3;
        let a0 = l(bc.theta0);
        let a1 = l(bc.dtheta0);
        let a2 = l(bc.ddtheta0) * l(0.5);
        let h = l(bc.theta_t) - (a0 + a1 * tt + a2 * t2 + a6 * t6);
        let hv = (l(bc.dtheta_t) - (a1 + l(2.0) * a2 * tt + l(6.0) * a6 * t5)) * tt;
        let ha = (l(bc.ddtheta_t) - (l(2.0) * a2 + l(30.0) * a6 * t4)) * t2;
        let b3 = l(10.0) * h - l(4.0) * hv + l(0.5) * ha;
        let b4 = l(-15.0) * h + l(7.0) * hv - ha;
        let b5 = l(6.0) * h - l(3.0) * hv + l(0.5) * ha;
        Sextic {
            coeffs: [a0, a1, a2, b3 / t3, b4 / t4, b5 / t5, a6],
            duration,
        }
    }

    /// θ(t).
    pub fn theta(&self, t: T) -> T {
        let c = &self.coeffs;
        c.iter().rev().fold(T::zero(), |acc, &a| acc * t + a)
    }

    /// θ̇(t).
    pub fn dtheta(&self, t: T) -> T {
        let c = &self.coeffs;
        (1..7)
            .rev()
            .fold(T::zero(), |acc, k| acc * t + c[k] * T::lit(k as f64))
    }

    /// θ̈(t).
    pub fn ddtheta(&self, t: T) -> T {
        let c = &self.coeffs;
        (2..7).rev().fold(T::zero(), |acc, k| {
            acc * t + c[k] * T::lit((k * (k - 1)) as f64)
        })
    }

    /// The sample times `t_k = T·k/(K−1)`, k = 0..K−1 (both ends included; K ≥ 2).
    pub fn sample_time(&self, k: usize, samples: usize) -> T {
        self.duration * T::lit(k as f64) / T::lit((samples - 1) as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn rel_close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
    }

    proptest! {
        /// The six boundary conditions hold when substituted back, with non-zero end
        /// velocities and accelerations (SPEC §3 [fix]: this is what the paper's a_4 fails).
        #[test]
        fn boundary_conditions_substitute_back(
            th0 in -6.0..6.0f64, v0 in -3.0..3.0f64, acc0 in -3.0..3.0f64,
            tht in -6.0..6.0f64, vt in -3.0..3.0f64, acct in -3.0..3.0f64,
            a6 in -0.5..0.5f64, dur in 0.5..6.0f64,
        ) {
            let bc = Boundary { theta0: th0, dtheta0: v0, ddtheta0: acc0,
                theta_t: tht, dtheta_t: vt, ddtheta_t: acct };
            let s = Sextic::new(&bc, a6, dur);
            prop_assert!(rel_close(s.theta(0.0), th0, 1e-9));
            prop_assert!(rel_close(s.dtheta(0.0), v0, 1e-9));
            prop_assert!(rel_close(s.ddtheta(0.0), acc0, 1e-9));
            prop_assert!(rel_close(s.theta(dur), tht, 1e-9), "θ(T) {} vs {}", s.theta(dur), tht);
            prop_assert!(rel_close(s.dtheta(dur), vt, 1e-9), "θ̇(T) {} vs {}", s.dtheta(dur), vt);
            prop_assert!(rel_close(s.ddtheta(dur), acct, 1e-9), "θ̈(T) {} vs {}", s.ddtheta(dur), acct);
            prop_assert_eq!(s.coeffs[6], a6);
        }

        /// With zero end derivatives the sextic is the quintic blend plus a6 t³(t−T)³.
        #[test]
        fn rest_to_rest_closed_form(th0 in -6.0..6.0f64, tht in -6.0..6.0f64,
                                    a6 in -0.5..0.5f64, dur in 0.5..6.0f64, u in 0.0..1.0f64) {
            let bc = Boundary { theta0: th0, theta_t: tht, ..Default::default() };
            let s = Sextic::new(&bc, a6, dur);
            let t = u * dur;
            let want = th0 + (tht - th0) * (10.0 * u.powi(3) - 15.0 * u.powi(4) + 6.0 * u.powi(5))
                + a6 * t.powi(3) * (t - dur).powi(3);
            prop_assert!(rel_close(s.theta(t), want, 1e-9));
        }

        /// Derivatives agree with central differences of θ.
        #[test]
        fn derivatives_match_finite_differences(th0 in -3.0..3.0f64, tht in -3.0..3.0f64,
                v0 in -1.0..1.0f64, a6 in -0.1..0.1f64, dur in 1.0..4.0f64, u in 0.1..0.9f64) {
            let bc = Boundary { theta0: th0, dtheta0: v0, theta_t: tht, ..Default::default() };
            let s = Sextic::new(&bc, a6, dur);
            let (t, h) = (u * dur, 1e-4);
            let fd1 = (s.theta(t + h) - s.theta(t - h)) / (2.0 * h);
            let fd2 = (s.dtheta(t + h) - s.dtheta(t - h)) / (2.0 * h);
            prop_assert!((fd1 - s.dtheta(t)).abs() < 1e-5);
            prop_assert!((fd2 - s.ddtheta(t)).abs() < 1e-5);
        }
    }

    /// The paper's printed a_4 (7 θ̇_T T over 2T⁴) violates θ(T) once θ̇_T ≠ 0; ours does not.
    #[test]
    fn printed_a4_differs_by_the_fix() {
        let bc = Boundary {
            theta0: 0.2,
            dtheta0: 0.0,
            ddtheta0: 0.0,
            theta_t: 1.0,
            dtheta_t: 0.5,
            ddtheta_t: 0.0,
        };
        let dur: f64 = 2.0;
        let s = Sextic::new(&bc, 0.0, dur);
        let ours = 2.0 * dur.powi(4) * s.coeffs[4];
        let fixed = 30.0 * 0.2 - 30.0 * 1.0 + 14.0 * 0.5 * dur;
        let printed = 30.0 * 0.2 - 30.0 * 1.0 + 7.0 * 0.5 * dur;
        assert!((ours - fixed).abs() < 1e-12, "{ours} vs {fixed}");
        assert!((ours - printed).abs() > 1.0);
    }
}
