//! Capsule clearance between robot links and wires (SPEC §2).
//!
//! Conventions: a segment is its two end points; a zero-length segment is a point. The distance
//! between two segments is the exact minimum of `|P(s) − Q(t)|` over `s, t ∈ [0, 1]`. It is a
//! convex problem, so the minimum is either the unconstrained critical point (when it lies inside
//! the unit square and the segments are not parallel) or lies on the square's boundary, where
//! each edge is an end point against the other segment. We evaluate every candidate and keep the
//! smallest: no division by the parallel-case determinant can decide the result, and parallel,
//! collinear, zero-length and crossing pairs need no special branches beyond the clamps.
//!
//! Link `i` (1..6) is `p_{i-1} → p_i` with radius `r_L`; wire `w` has radius `r_w`. Link `i`
//! touches wire `w` when `d(link_i, wire_w) < r_L + r_w + r_safe` (eq. 1, strict). Per link the
//! feature is `d^i = min_w d(link_i, wire_w)`; `f_ob = 1` means collision-free (SPEC \[fix\]).

use super::robot::Kinematics;
use super::{Real, JOINTS, V3};
use serde::{Deserialize, Serialize};

/// A straight wire (an obstacle): a capsule from `from` to `to` with radius `radius` (cm).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Wire {
    /// One end point (cm).
    pub from: [f64; 3],
    /// The other end point (cm).
    pub to: [f64; 3],
    /// Wire radius r_O (cm).
    pub radius: f64,
}

/// Distance from point `p` to segment `a → b`; a zero-length segment is the point `a`.
pub fn point_segment_distance<T: Real>(p: V3<T>, a: V3<T>, b: V3<T>) -> T {
    (segment_nearest(p, a, b) - p).norm()
}

/// The point of segment `a → b` nearest `p` (`a` for a zero-length segment).
fn segment_nearest<T: Real>(p: V3<T>, a: V3<T>, b: V3<T>) -> V3<T> {
    let ab = b - a;
    let len2 = ab.dot(&ab);
    let t = if len2 > T::zero() {
        ((p - a).dot(&ab) / len2).clamp(T::zero(), T::one())
    } else {
        T::zero()
    };
    a + ab * t
}

/// Exact minimum distance between segments `p1 → q1` and `p2 → q2`.
pub fn segment_distance<T: Real>(p1: V3<T>, q1: V3<T>, p2: V3<T>, q2: V3<T>) -> T {
    // Boundary of the (s, t) square: each end point against the other segment.
    let mut best = point_segment_distance(p1, p2, q2)
        .min(point_segment_distance(q1, p2, q2))
        .min(point_segment_distance(p2, p1, q1))
        .min(point_segment_distance(q2, p1, q1));
    if let Some((s, t)) = interior_point(p1, q1, p2, q2) {
        best = best.min((p1 + (q1 - p1) * s - p2 - (q2 - p2) * t).norm());
    }
    best
}

/// The interior critical point `(s, t)` of two non-parallel segments' lines, when it lies
/// strictly inside both segments: with n = d1 × d2 and w = p2 − p1 the closest points of the
/// lines are s = ((w × d2)·n)/|n|², t = ((w × d1)·n)/|n|². The cross product keeps |n|²
/// accurate for nearly parallel pairs, where a·e − b² cancels.
fn interior_point<T: Real>(p1: V3<T>, q1: V3<T>, p2: V3<T>, q2: V3<T>) -> Option<(T, T)> {
    let d1 = q1 - p1;
    let d2 = q2 - p2;
    let n = d1.cross(&d2);
    let nn = n.dot(&n);
    if nn > T::zero() {
        let w = p2 - p1;
        let s = w.cross(&d2).dot(&n) / nn;
        let t = w.cross(&d1).dot(&n) / nn;
        if s > T::zero() && s < T::one() && t > T::zero() && t < T::one() {
            return Some((s, t));
        }
    }
    None
}

/// The shortest vector from segment `p1 → q1` to segment `p2 → q2`: `Q(t) − P(s)` at the
/// pair of points where their distance is smallest, so its norm is [`segment_distance`]. It is
/// unique even where the closest points are not (parallel overlapping segments): the set of
/// differences `Q(t) − P(s)` is a parallelogram, and a convex set has one point nearest the
/// origin. The candidates are those of [`segment_distance`].
pub fn segment_vector<T: Real>(p1: V3<T>, q1: V3<T>, p2: V3<T>, q2: V3<T>) -> V3<T> {
    segment_closest(p1, q1, p2, q2).1
}

/// [`segment_vector`] with the point `P(s)` of the first segment it starts from: `(P(s),
/// Q(t) − P(s))`, the first of equal candidates (one of the nearest points where they are
/// not unique).
pub fn segment_closest<T: Real>(p1: V3<T>, q1: V3<T>, p2: V3<T>, q2: V3<T>) -> (V3<T>, V3<T>) {
    let nearest = segment_nearest;
    let (n2, n3) = (nearest(p2, p1, q1), nearest(q2, p1, q1));
    let mut candidates = [
        (p1, nearest(p1, p2, q2) - p1),
        (q1, nearest(q1, p2, q2) - q1),
        (n2, p2 - n2),
        (n3, q2 - n3),
        (p1, V3::new(T::lit(f64::INFINITY), T::zero(), T::zero())),
    ];
    if let Some((s, t)) = interior_point(p1, q1, p2, q2) {
        let a = p1 + (q1 - p1) * s;
        candidates[4] = (a, p2 + (q2 - p2) * t - p1 - (q1 - p1) * s);
    }
    let mut best = candidates[0];
    for c in &candidates[1..] {
        if c.1.norm_squared() < best.1.norm_squared() {
            best = *c;
        }
    }
    best
}

/// The gradient observation's values (`env.observation = "gradient"`): `∂m/∂q_j` (cm/rad)
/// of the smallest margin m = distance − (r_L + r_O + r_safe) over every link and wire (the
/// first link, then the first wire, of equal ones). Link i (`p_i → p_{i+1}`) moves rigidly
/// with joints 0..=i, joint j turning about its axis z_j through p_j, so at the link's point
/// `a` nearest the wire (at `u` from it) `∂m/∂q_j = −(u/|u|) · (z_j × (a − p_j))` for j ≤ i and
/// 0 after (the envelope theorem: the nearest points may stay put to first order). It says
/// which joint motion opens the tightest clearance and how fast. Zero with no wires, and
/// where the link's axis meets the wire's (u = 0).
pub fn margin_gradient<T: Real>(
    kinematics: &Kinematics<T>,
    wires: &[Wire],
    link_radius: f64,
    safety: f64,
) -> [T; JOINTS] {
    tightest_margin(kinematics, wires, link_radius, safety).1
}

/// The smallest margin over every link and wire (+∞ with no wires) and its
/// [`margin_gradient`].
pub fn tightest_margin<T: Real>(
    kinematics: &Kinematics<T>,
    wires: &[Wire],
    link_radius: f64,
    safety: f64,
) -> (T, [T; JOINTS]) {
    let points = &kinematics.points;
    let mut best = T::lit(f64::INFINITY);
    let mut tight: Option<(usize, V3<T>, V3<T>)> = None;
    for i in 0..JOINTS {
        for wire in wires {
            let (o1, o2) = (super::v3::<T>(wire.from), super::v3::<T>(wire.to));
            let (a, u) = segment_closest(points[i], points[i + 1], o1, o2);
            let margin = u.norm() - T::lit(link_radius + wire.radius + safety);
            if margin < best {
                best = margin;
                tight = Some((i, a, u));
            }
        }
    }
    match tight {
        Some((link, a, u)) => (best, pair_gradient(kinematics, link, a, u)),
        None => (best, [T::zero(); JOINTS]),
    }
}

/// The gradient over the joints of one link–wire pair's margin ([`margin_gradient`]'s
/// formula): link `link` at its point `a` nearest the wire, `u` from it to the wire;
/// `−(u/|u|) · (z_j × (a − p_j))` for j ≤ link, 0 after, and zero where u = 0.
pub fn pair_gradient<T: Real>(
    kinematics: &Kinematics<T>,
    link: usize,
    a: V3<T>,
    u: V3<T>,
) -> [T; JOINTS] {
    let mut out = [T::zero(); JOINTS];
    let d = u.norm();
    if d > T::zero() {
        let away = -u / d;
        for (j, g) in out.iter_mut().enumerate().take(link + 1) {
            *g = away.dot(&joint_axis(kinematics, j).cross(&(a - kinematics.points[j])));
        }
    }
    out
}

/// The safety shield (`env.shield_margin` = s > 0) on a step `dq` (rad) from a configuration
/// whose smallest margin is `margin` (cm) with gradient `gradient` ([`tightest_margin`]): when
/// the margin predicted to first order, m + g · dq, falls below s, the step is moved along g
/// by the least that brings the prediction to s (the closed-form projection onto the half
/// space g · dq ≥ s − m), then clipped to ±`limit` per joint. Unchanged otherwise, with no
/// wire (m = +∞), or where g = 0.
pub fn shield<T: Real>(
    margin: T,
    gradient: &[T; JOINTS],
    dq: [T; JOINTS],
    s: T,
    limit: T,
) -> [T; JOINTS] {
    let (mut predicted, mut gg) = (margin, T::zero());
    for j in 0..JOINTS {
        predicted += gradient[j] * dq[j];
        gg += gradient[j] * gradient[j];
    }
    if predicted >= s || gg <= T::zero() {
        return dq;
    }
    let k = (s - predicted) / gg;
    std::array::from_fn(|j| (dq[j] + k * gradient[j]).clamp(-limit, limit))
}

/// Joint j's axis z_j in base coordinates: the base's z for joint 0, then frame j's.
pub fn joint_axis<T: Real>(kinematics: &Kinematics<T>, j: usize) -> V3<T> {
    if j == 0 {
        V3::new(T::zero(), T::zero(), T::one())
    } else {
        kinematics.frames[j - 1].rot.column(2).into_owned()
    }
}

/// The extended observation's wire vectors (`env.observation = "extended"`): per link, the
/// direction of the shortest segment from link `p_{i-1} → p_i` to its nearest wire
/// ([`segment_vector`]), with the link's margin to that wire as its length: `distance − (r_L +
/// r_O + r_safe)` with r_O that wire's radius, 0 where it is negative (in collision). The
/// nearest wire is the one of the smallest margin ([`Clearance::nearest_wire`]; the first of
/// equal ones), so the vector says both where the wire is and how far the link is from
/// touching it, which the distance alone does not when wire radii differ. Scaled down to
/// length `cap` when longer (the distance's cap); zero with no wires.
pub fn link_wire_vectors<T: Real>(
    points: &[V3<T>; JOINTS + 1],
    wires: &[Wire],
    link_radius: f64,
    safety: f64,
    cap: f64,
) -> [V3<T>; JOINTS] {
    let mut out = [V3::zeros(); JOINTS];
    for (i, v) in out.iter_mut().enumerate() {
        let mut best = T::lit(f64::INFINITY);
        for wire in wires {
            let (o1, o2) = (super::v3::<T>(wire.from), super::v3::<T>(wire.to));
            let u = segment_vector(points[i], points[i + 1], o1, o2);
            let d = u.norm();
            let margin = d - T::lit(link_radius + wire.radius + safety);
            if margin < best {
                best = margin;
                // Along u, the margin long (0 in collision, and where u is 0).
                *v = if d > T::zero() {
                    u * (margin.max(T::zero()) / d)
                } else {
                    V3::zeros()
                };
            }
        }
        let len = best.max(T::zero());
        let cap = T::lit(cap);
        if len > cap && len.is_finite() {
            *v *= cap / len;
        }
    }
    out
}

/// Per-link clearance of one configuration against a set of wires.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clearance<T: Real> {
    /// `d^i`: distance from link i to the nearest wire (cm); +∞ with no wires.
    pub distance: [T; JOINTS],
    /// Index of the wire that sets the link's margin (the smallest `distance − threshold`).
    pub nearest_wire: [Option<usize>; JOINTS],
    /// Per link, the smallest `distance − (r_L + r_w + r_safe)` over wires; +∞ with no wires.
    pub margin: [T; JOINTS],
    /// `f_ob`: 1 when no link touches any wire, else 0.
    pub f_ob: u32,
}

impl<T: Real> Clearance<T> {
    /// The smallest margin over links (negative when in collision); +∞ with no wires.
    pub fn min_margin(&self) -> T {
        self.margin
            .iter()
            .fold(T::lit(f64::INFINITY), |m, &x| m.min(x))
    }
}

/// Clearance of the links `p_{i-1} → p_i` (radius `link_radius`) against `wires`, with the
/// safety margin `safety`.
pub fn link_clearance<T: Real>(
    points: &[V3<T>; JOINTS + 1],
    wires: &[Wire],
    link_radius: f64,
    safety: f64,
) -> Clearance<T> {
    let inf = T::lit(f64::INFINITY);
    let mut out = Clearance {
        distance: [inf; JOINTS],
        nearest_wire: [None; JOINTS],
        margin: [inf; JOINTS],
        f_ob: 1,
    };
    for (w, wire) in wires.iter().enumerate() {
        let (o1, o2) = (super::v3::<T>(wire.from), super::v3::<T>(wire.to));
        let threshold = T::lit(link_radius + wire.radius + safety);
        for i in 0..JOINTS {
            let d = segment_distance(points[i], points[i + 1], o1, o2);
            out.distance[i] = out.distance[i].min(d);
            let m = d - threshold;
            if m < out.margin[i] {
                out.margin[i] = m;
                out.nearest_wire[i] = Some(w);
            }
            if d < threshold {
                out.f_ob = 0;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests;
