//! The certified path check: does any link come within its threshold of a wire anywhere along
//! a joint path's continuous motion, not only at its waypoints?
//!
//! The motion between consecutive waypoints `q_a → q_b` is linear in joint space,
//! `q(τ) = q_a + τ Δq`, `τ ∈ [0, 1]`. The check is conservative advancement, in float64:
//!
//! **The bound.** Joint j turns about the axis `z_{j−1}` through `p_{j−1}`. A point `x` of
//! link i (the segment `p_{i−1} → p_i`) moves at `|ẋ| ≤ Σ_{j ≤ i} |q̇_j| ρ_j(x)`, `ρ_j(x)`
//! its distance from axis j, and `ρ_j(x) ≤ |a_j| + Σ_{m = j+1}^{i} √(a_m² + d_m²)`: the step
//! from `p_{j−1}` to `p_j` leaves the axis by exactly `|a_j|` (its `d_j` runs along it), and
//! every later DH step has the fixed length `√(a_m² + d_m²)` whatever the joints do. The end
//! points bound the segment (a point of it is a convex combination of them), so along the
//! motion no point of link i travels farther than `B_i = Σ_j R_{j,i} |Δq_j|`, with `R_{j,i}`
//! that constant ([`LeverArms`]). A link's margin (its distance to the nearest wire minus
//! `r_L + r_w + r_safe`) is 1-Lipschitz in the link's points, so `m_i(τ) ≥ m_i(0) − τ B_i`
//! and `m_i(τ) ≥ m_i(1) − (1 − τ) B_i`: over the segment,
//! `m_i ≥ min(m_i(0), m_i(1), (m_i(0) + m_i(1) − B_i) / 2)`.
//!
//! **The check.** A segment whose every link keeps that lower bound above 0 is certified
//! clear. Otherwise it is split at its middle, the middle configuration is evaluated exactly
//! (a margin ≤ 0 there is a collision, reported with where it is), and both halves are
//! checked in turn. A piece shorter than [`CertifyLimits::min_step`] on every joint that is
//! still not certified is reported as not certified (a grazing contact cannot be told from a
//! touch): the answer is never "clear" without a proof. Every waypoint is also checked against
//! the joint limits (the box is convex, so the segments between them stay inside).

use crate::model::{link_clearance, Robot, Wire, JOINTS};
use serde::Serialize;

/// `R_{j,i}`: how far a point of link i can be from joint j's axis (cm), for every
/// configuration (see the module doc). Row j (joint), column i (link), zero for j > i.
#[derive(Debug, Clone, PartialEq)]
pub struct LeverArms(pub [[f64; JOINTS]; JOINTS]);

impl LeverArms {
    /// The lever arms of `robot`'s DH table.
    pub fn of(robot: &Robot) -> LeverArms {
        let len: [f64; JOINTS] = std::array::from_fn(|m| robot.dh[m].a.hypot(robot.dh[m].d));
        let mut r = [[0.0; JOINTS]; JOINTS];
        for (j, row) in r.iter_mut().enumerate() {
            for (i, cell) in row.iter_mut().enumerate().skip(j) {
                // Link i + 1 (0-based i) ends at p_{i+1}; joint j + 1 turns about the axis
                // through p_j.
                *cell = robot.dh[j].a.abs() + len[j + 1..=i].iter().sum::<f64>();
            }
        }
        LeverArms(r)
    }

    /// `B_i` of every link for the joint change `dq`: how far any point of link i can travel
    /// along the linear motion by `dq` (cm).
    pub fn travel(&self, dq: &[f64; JOINTS]) -> [f64; JOINTS] {
        std::array::from_fn(|i| (0..=i).map(|j| self.0[j][i] * dq[j].abs()).sum())
    }
}

/// The check's resolution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CertifyLimits {
    /// A piece of motion shorter than this on every joint (rad) that is still not certified
    /// is reported as not certified.
    pub min_step: f64,
    /// An extra margin (cm) demanded beyond `r_L + r_w + r_safe` (0: the env's threshold).
    pub clearance: f64,
}

impl Default for CertifyLimits {
    fn default() -> Self {
        CertifyLimits {
            min_step: 1e-6,
            clearance: 0.0,
        }
    }
}

/// A point of a path: segment `segment` (waypoint `segment` to `segment + 1`) at fraction
/// `tau`, and the link and wire that set the margin there.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PathPoint {
    /// Segment index.
    pub segment: usize,
    /// Fraction along the segment.
    pub tau: f64,
    /// Link (1..6).
    pub link: usize,
    /// Wire index.
    pub wire: Option<usize>,
}

/// Why a path is not certified.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Violation {
    /// A configuration of the motion is within the threshold (margin ≤ 0).
    Collision {
        /// Where.
        at: PathPoint,
        /// Its margin (cm, ≤ 0).
        margin: f64,
    },
    /// The bound could not be closed down to `min_step` (a grazing contact).
    Unresolved {
        /// Where.
        at: PathPoint,
        /// The lower bound left there (cm, ≤ 0).
        bound: f64,
    },
    /// A waypoint is outside the joint limits.
    OutOfRange {
        /// Waypoint index.
        waypoint: usize,
        /// Joint (1..6).
        joint: usize,
    },
    /// A waypoint is not finite.
    NotFinite {
        /// Waypoint index.
        waypoint: usize,
    },
}

/// What the check found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Certificate {
    /// No violation: every configuration of the motion keeps every margin above 0.
    pub certified: bool,
    /// The first violation found, if any.
    pub violation: Option<Violation>,
    /// The smallest margin at an evaluated configuration (cm; +∞ with no wires).
    pub min_clearance: f64,
    /// Where it is.
    pub min_at: Option<PathPoint>,
    /// A lower bound of the margin over the whole motion (cm; the certificate's strength).
    pub lower_bound: f64,
    /// Configurations evaluated.
    pub evaluations: usize,
}

/// The checker of one scenario: the arm, its lever arms, the wires and the thresholds.
#[derive(Debug, Clone)]
pub struct PathChecker<'a> {
    robot: &'a Robot,
    arms: LeverArms,
    wires: &'a [Wire],
    link_radius: f64,
    safety: f64,
    q_min: [f64; JOINTS],
    q_max: [f64; JOINTS],
    limits: CertifyLimits,
}

/// Per-link margins of one configuration, and the wire of each.
type Margins = ([f64; JOINTS], [Option<usize>; JOINTS]);

impl<'a> PathChecker<'a> {
    /// A checker for `wires` around `robot` (link radius `r_L`, safety margin `r_safe`, both
    /// cm), the joint limits `q_min < q < q_max`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        robot: &'a Robot,
        wires: &'a [Wire],
        link_radius: f64,
        safety: f64,
        q_min: [f64; JOINTS],
        q_max: [f64; JOINTS],
        limits: CertifyLimits,
    ) -> PathChecker<'a> {
        PathChecker {
            arms: LeverArms::of(robot),
            robot,
            wires,
            link_radius,
            safety,
            q_min,
            q_max,
            limits,
        }
    }

    fn margins(&self, q: &[f64; JOINTS]) -> Margins {
        let c = link_clearance::<f64>(
            &self.robot.joint_points(q),
            self.wires,
            self.link_radius,
            self.safety + self.limits.clearance,
        );
        (c.margin, c.nearest_wire)
    }

    /// Checks the motion through `path` (linear between consecutive waypoints).
    pub fn check(&self, path: &[[f64; JOINTS]]) -> Certificate {
        let mut c = Certificate {
            certified: true,
            violation: None,
            min_clearance: f64::INFINITY,
            min_at: None,
            lower_bound: f64::INFINITY,
            evaluations: 0,
        };
        for (k, q) in path.iter().enumerate() {
            if q.iter().any(|x| !x.is_finite()) {
                return c.fail(Violation::NotFinite { waypoint: k });
            }
            if let Some(j) = (0..JOINTS).find(|&j| q[j] <= self.q_min[j] || q[j] >= self.q_max[j]) {
                return c.fail(Violation::OutOfRange {
                    waypoint: k,
                    joint: j + 1,
                });
            }
        }
        if self.wires.is_empty() {
            return c;
        }
        let Some(first) = path.first() else {
            return c;
        };
        let mut ma = self.margins(first);
        c.evaluations += 1;
        c.note(&ma, 0, 0.0);
        if let Some(v) = collision(&ma, 0, 0.0) {
            return c.fail(v);
        }
        for (s, pair) in path.windows(2).enumerate() {
            let mb = self.margins(&pair[1]);
            c.evaluations += 1;
            c.note(&mb, s, 1.0);
            if let Some(v) = collision(&mb, s, 1.0) {
                return c.fail(v);
            }
            if let Err(v) = self.segment(&mut c, s, &pair[0], &pair[1], ma, mb) {
                return c.fail(v);
            }
            ma = mb;
        }
        c
    }

    /// Certifies segment `s` from `qa` (margins `ma`) to `qb` (`mb`), splitting as needed.
    fn segment(
        &self,
        c: &mut Certificate,
        s: usize,
        qa: &[f64; JOINTS],
        qb: &[f64; JOINTS],
        ma: Margins,
        mb: Margins,
    ) -> Result<(), Violation> {
        // Pieces to certify: (τ0, τ1, q at τ0, q at τ1, margins at both ends).
        let mut stack = vec![(0.0, 1.0, *qa, *qb, ma, mb)];
        while let Some((t0, t1, q0, q1, m0, m1)) = stack.pop() {
            let dq: [f64; JOINTS] = std::array::from_fn(|j| q1[j] - q0[j]);
            let travel = self.arms.travel(&dq);
            let (mut bound, mut link) = (f64::INFINITY, 0);
            for (i, &b_i) in travel.iter().enumerate() {
                let (a, b) = (m0.0[i], m1.0[i]);
                let lb = a.min(b).min(0.5 * (a + b - b_i));
                if lb < bound {
                    (bound, link) = (lb, i);
                }
            }
            if bound > 0.0 {
                c.lower_bound = c.lower_bound.min(bound);
                continue;
            }
            let mid = 0.5 * (t0 + t1);
            let at = PathPoint {
                segment: s,
                tau: mid,
                link: link + 1,
                wire: m0.1[link].or(m1.1[link]),
            };
            if dq.iter().all(|d| d.abs() < self.limits.min_step) {
                return Err(Violation::Unresolved { at, bound });
            }
            let qm: [f64; JOINTS] = std::array::from_fn(|j| q0[j] + 0.5 * dq[j]);
            let mm = self.margins(&qm);
            c.evaluations += 1;
            c.note(&mm, s, mid);
            if let Some(v) = collision(&mm, s, mid) {
                return Err(v);
            }
            // The first half is checked first (pushed last).
            stack.push((mid, t1, qm, q1, mm, m1));
            stack.push((t0, mid, q0, qm, m0, mm));
        }
        Ok(())
    }
}

/// A collision at an evaluated configuration (margins `m`, segment `s`, fraction `tau`).
fn collision(m: &Margins, s: usize, tau: f64) -> Option<Violation> {
    let (i, &margin) =
        m.0.iter()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(b.1))
            .expect("six links");
    (margin <= 0.0 || margin.is_nan()).then_some(Violation::Collision {
        at: PathPoint {
            segment: s,
            tau,
            link: i + 1,
            wire: m.1[i],
        },
        margin,
    })
}

impl Certificate {
    fn note(&mut self, m: &Margins, s: usize, tau: f64) {
        for i in 0..JOINTS {
            if m.0[i] < self.min_clearance {
                self.min_clearance = m.0[i];
                self.min_at = Some(PathPoint {
                    segment: s,
                    tau,
                    link: i + 1,
                    wire: m.1[i],
                });
            }
        }
    }

    fn fail(mut self, v: Violation) -> Certificate {
        self.certified = false;
        self.violation = Some(v);
        self.lower_bound = match v {
            Violation::Collision { margin, .. } => margin,
            Violation::Unresolved { bound, .. } => bound,
            _ => f64::NEG_INFINITY,
        };
        self
    }
}

/// Samples per segment of the independent check of returned plans.
pub const DENSE: usize = 100;

/// Whether any of `DENSE + 1` samples of any segment of `path` is within the threshold of
/// `run`'s arm in scenario `s` (its safety margin plus `planner.clearance`).
pub fn dense_collides(
    run: &crate::run::Run,
    s: &crate::problem::scenario::Scenario,
    path: &[[f64; JOINTS]],
) -> bool {
    let (robot, r) = (&run.problem.robot, &run.problem.reward);
    let safety = r.safety_margin + run.config.planner.clearance;
    path.windows(2).any(|w| {
        (0..=DENSE).any(|k| {
            let t = k as f64 / DENSE as f64;
            let q: [f64; JOINTS] = std::array::from_fn(|j| w[0][j] + t * (w[1][j] - w[0][j]));
            link_clearance::<f64>(&robot.joint_points(&q), &s.wires, r.link_radius, safety)
                .min_margin()
                <= 0.0
        })
    })
}

#[cfg(test)]
mod tests;
