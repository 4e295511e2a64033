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
//! feature is `d^i = min_w d(link_i, wire_w)`; `f_ob = 1` means collision-free (SPEC [fix]).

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
    let ab = b - a;
    let len2 = ab.dot(&ab);
    let t = if len2 > T::zero() {
        ((p - a).dot(&ab) / len2).clamp(T::zero(), T::one())
    } else {
        T::zero()
    };
    (a + ab * t - p).norm()
}

/// Exact minimum distance between segments `p1 → q1` and `p2 → q2`.
pub fn segment_distance<T: Real>(p1: V3<T>, q1: V3<T>, p2: V3<T>, q2: V3<T>) -> T {
    // Boundary of the (s, t) square: each end point against the other segment.
    let mut best = point_segment_distance(p1, p2, q2)
        .min(point_segment_distance(q1, p2, q2))
        .min(point_segment_distance(p2, p1, q1))
        .min(point_segment_distance(q2, p1, q1));
    // Interior critical point of |p1 + s d1 − p2 − t d2|², when the lines are not parallel.
    let d1 = q1 - p1;
    let d2 = q2 - p2;
    let r = p1 - p2;
    let a = d1.dot(&d1);
    let e = d2.dot(&d2);
    let b = d1.dot(&d2);
    let c = d1.dot(&r);
    let f = d2.dot(&r);
    let denom = a * e - b * b;
    if denom > T::zero() {
        let s = (b * f - c * e) / denom;
        let t = (a * f - b * c) / denom;
        if s > T::zero() && s < T::one() && t > T::zero() && t < T::one() {
            best = best.min((r + d1 * s - d2 * t).norm());
        }
    }
    best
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
