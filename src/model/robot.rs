//! Serial-arm forward kinematics from a standard Denavit–Hartenberg table (SPEC §1).
//!
//! Conventions: link transform `A_i = Rz(θ_i) · Tz(d_i) · Tx(a_i) · Rx(α_i)` with
//! `θ_i = q_i + offset_i`; base frame `T_0 = I`; `T_i = T_{i-1} · A_i`; joint origin
//! `p_i = T_i[0..3, 3]`. `p_0` is the base origin, `p_6` the end effector. Lengths in cm,
//! angles in rad. The Puma 560 table of SPEC §1 is [`Robot::puma560`].

use super::{Real, V3};
use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

/// Number of joints the model and the environment are built for (the 30-value state of SPEC §5).
pub const JOINTS: usize = 6;

/// One row of a standard DH table.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DhRow {
    /// Link twist α (rad): rotation about the new x axis.
    pub alpha: f64,
    /// Link offset d (cm): translation along the previous z axis.
    pub d: f64,
    /// Link length a (cm): translation along the new x axis.
    pub a: f64,
    /// Joint-angle offset (rad) added to q before the Rz rotation.
    #[serde(default)]
    pub offset: f64,
}

/// A 6-joint serial arm described by its DH table.
#[derive(Debug, Clone, PartialEq)]
pub struct Robot {
    /// The DH rows, base to tip.
    pub dh: [DhRow; JOINTS],
}

/// A rigid frame: rotation and origin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame<T: Real> {
    /// Rotation matrix (columns are the frame's axes in base coordinates).
    pub rot: Matrix3<T>,
    /// Origin in base coordinates (cm).
    pub origin: V3<T>,
}

/// Joint origins `p_0..p_6` and frames `T_1..T_6` of one configuration.
#[derive(Debug, Clone, Copy)]
pub struct Kinematics<T: Real> {
    /// `p_0` (base) to `p_6` (end effector).
    pub points: [V3<T>; JOINTS + 1],
    /// `T_1` to `T_6`.
    pub frames: [Frame<T>; JOINTS],
}

impl Robot {
    /// The Puma 560 of SPEC §1.
    pub fn puma560() -> Self {
        use std::f64::consts::FRAC_PI_2;
        let row = |alpha, d, a| DhRow {
            alpha,
            d,
            a,
            offset: 0.0,
        };
        Robot {
            dh: [
                row(FRAC_PI_2, 0.0, 0.0),
                row(0.0, 0.0, 43.0),
                row(-FRAC_PI_2, 15.0, 2.0),
                row(FRAC_PI_2, 43.0, 0.0),
                row(-FRAC_PI_2, 0.0, 0.0),
                row(0.0, 0.0, 0.0),
            ],
        }
    }

    /// Forward kinematics: frames and joint origins at configuration `q`.
    pub fn kinematics<T: Real>(&self, q: &[T; JOINTS]) -> Kinematics<T> {
        let mut rot = Matrix3::<T>::identity();
        let mut origin = V3::<T>::zeros();
        let mut points = [origin; JOINTS + 1];
        let mut frames = [Frame { rot, origin }; JOINTS];
        for (i, row) in self.dh.iter().enumerate() {
            let theta = q[i] + T::lit(row.offset);
            let (st, ct) = theta.sin_cos();
            let (sa, ca) = T::lit(row.alpha).sin_cos();
            let (a, d) = (T::lit(row.a), T::lit(row.d));
            // A_i = Rz(θ) Tz(d) Tx(a) Rx(α): rotation part and translation part.
            let a_rot = Matrix3::new(
                ct,
                -st * ca,
                st * sa, //
                st,
                ct * ca,
                -ct * sa, //
                T::zero(),
                sa,
                ca,
            );
            let a_pos = V3::new(a * ct, a * st, d);
            origin += rot * a_pos;
            rot *= a_rot;
            points[i + 1] = origin;
            frames[i] = Frame { rot, origin };
        }
        Kinematics { points, frames }
    }

    /// Joint origins `p_0..p_6` at configuration `q`.
    pub fn joint_points<T: Real>(&self, q: &[T; JOINTS]) -> [V3<T>; JOINTS + 1] {
        self.kinematics(q).points
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(p: V3<f64>, want: [f64; 3], tol: f64) -> bool {
        (p - V3::new(want[0], want[1], want[2])).norm() < tol
    }

    /// SPEC §1: the paper's start and goal put the end effector at [50,0,0] and [0,50,0].
    #[test]
    fn paper_start_and_goal_reach_their_points() {
        let r = Robot::puma560();
        let qs = [2.8369, 2.1575, 0.4422, 0.0, 0.5419, -0.3047];
        let qg = [4.4077, 2.1575, 0.4422, 0.0, 0.5419, 1.2661];
        let ps = r.joint_points(&qs)[6];
        let pg = r.joint_points(&qg)[6];
        assert!(close(ps, [50.0, 0.0, 0.0], 0.01), "p6(q_s) = {ps:?}");
        assert!(close(pg, [0.0, 50.0, 0.0], 0.01), "p6(q_g) = {pg:?}");
    }

    /// At q = 0 the Puma's joint origins follow from the table by hand.
    #[test]
    fn zero_pose_by_hand() {
        let p = Robot::puma560().joint_points(&[0.0f64; 6]);
        // T_1 = Rx(π/2), so z_1 = -y_0. Joint 2 adds a = 43 along x_0; joint 3 adds a = 2
        // along x_0 and d = 15 along z_2 = z_1 = -y_0, and its Rx(-π/2) undoes T_1's twist;
        // joint 4 adds d = 43 along z_0; joints 5 and 6 have zero lengths.
        let want = [
            [0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0],
            [43.0, 0.0, 0.0],
            [45.0, -15.0, 0.0],
            [45.0, -15.0, 43.0],
            [45.0, -15.0, 43.0],
            [45.0, -15.0, 43.0],
        ];
        for (i, w) in want.iter().enumerate() {
            assert!(close(p[i], *w, 1e-12), "p{i} = {:?}, want {w:?}", p[i]);
        }
    }

    /// Frames are rotations (orthonormal, det 1) and their origins are the joint points.
    #[test]
    fn frames_are_rigid() {
        let k = Robot::puma560().kinematics(&[0.3f64, -1.2, 2.0, 0.7, -0.4, 3.0]);
        for (i, f) in k.frames.iter().enumerate() {
            let e = (f.rot.transpose() * f.rot - Matrix3::identity()).norm();
            assert!(e < 1e-14, "frame {i} not orthonormal: {e}");
            assert!((f.rot.determinant() - 1.0).abs() < 1e-14);
            assert_eq!(f.origin, k.points[i + 1]);
        }
    }

    /// The f32 twin agrees with the f64 reference to float32 precision.
    #[test]
    fn f32_twin_matches() {
        let r = Robot::puma560();
        let q = [0.3f64, -1.2, 2.0, 0.7, -0.4, 3.0];
        let q32 = q.map(|x| x as f32);
        let a = r.joint_points(&q);
        let b = r.joint_points(&q32);
        for i in 0..7 {
            for c in 0..3 {
                assert!((a[i][c] - b[i][c] as f64).abs() < 1e-4);
            }
        }
    }
}
