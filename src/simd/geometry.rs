//! Segment–segment distance for 16 pairs at once: the lane twin of
//! [`crate::model::segment_distance`] (`shaders/common.wgsl` on the device).
//!
//! Ericson's closest points of two segments (Real-Time Collision Detection, §5.1.9), without
//! branches: with d₁ = q₁ − p₁, d₂ = q₂ − p₂, r = p₁ − p₂, a = d₁·d₁, b = d₁·d₂, c = d₁·r,
//! e = d₂·d₂, f = d₂·r, the lines' closest point on the first is s₀ = (bf − ce)/|d₁ × d₂|²
//! (0 for parallel lines), clamped to [0, 1]; then t = clamp((b s₀ + f)/e) is the second
//! segment's point nearest it and s = clamp((b t − c)/a) the first's point nearest that. Each
//! step minimises the distance over one parameter, so the pair ends at the minimum whenever
//! s₀ is the constrained minimum's s (Ericson's argument), and for parallel lines, where every
//! s on the overlap is one. A zero-length segment passes 1/a = 0 (or 1/e = 0) and stays at its
//! point. The link's 1/a is the robot's constant (a link is rigid), so one division remains.

use super::fk::V;
use super::lanes::F;

/// `a · b` lane by lane.
#[inline(always)]
pub fn dot(a: V, b: V) -> F {
    a[0].mul_add(b[0], a[1].mul_add(b[1], a[2] * b[2]))
}

/// `a − b`.
#[inline(always)]
pub fn sub(a: V, b: V) -> V {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// `a × b`.
#[inline(always)]
pub fn cross(a: V, b: V) -> V {
    [
        a[1].mul_add(b[2], -(a[2] * b[1])),
        a[2].mul_add(b[0], -(a[0] * b[2])),
        a[0].mul_add(b[1], -(a[1] * b[0])),
    ]
}

/// A splatted 3-vector.
#[inline(always)]
pub fn splat3(p: [f32; 3]) -> V {
    p.map(F::splat)
}

/// Squared distance between segments `p1 → q1` and `p2 → p2 + d2` and the shortest vector
/// from the second to the first (`P(s) − Q(t)` at the closest pair), given `inv_a` =
/// 1/|q1 − p1|² and `inv_e` = 1/|d2|² (0 for a point).
#[inline(always)]
pub fn segment_distance2(p1: V, q1: V, inv_a: F, p2: V, d2: V, inv_e: F) -> (F, V) {
    let (zero, one) = (F::zero(), F::splat(1.0));
    let d1 = sub(q1, p1);
    let r = sub(p1, p2);
    let b = dot(d1, d2);
    let c = dot(d1, r);
    let e = dot(d2, d2);
    let f = dot(d2, r);
    let n = cross(d1, d2);
    let denom = dot(n, n);
    let num = b.mul_add(f, -(c * e));
    let s0 = denom.gt(zero).select(num / denom, zero).clamp(zero, one);
    let t = (b.mul_add(s0, f) * inv_e).clamp(zero, one);
    let s = (b.mul_add(t, -c) * inv_a).clamp(zero, one);
    let mut g = r;
    for k in 0..3 {
        g[k] = d1[k].mul_add(s, d2[k].neg_mul_add(t, r[k]));
    }
    (dot(g, g), g)
}

/// Squared distance from the points `p` to segments `p2 → p2 + d2` and the shortest vector
/// from the segment to the point (`p − Q(t)`): [`segment_distance2`] for a zero-length first
/// segment, with its steps that a point does not need left out.
#[inline(always)]
pub fn point_distance2(p: V, p2: V, d2: V, inv_e: F) -> (F, V) {
    let (zero, one) = (F::zero(), F::splat(1.0));
    let r = sub(p, p2);
    let t = (dot(d2, r) * inv_e).clamp(zero, one);
    let mut g = r;
    for k in 0..3 {
        g[k] = d2[k].neg_mul_add(t, r[k]);
    }
    (dot(g, g), g)
}

/// 1/x, 0 for x = 0 (a zero-length segment).
pub fn inv_or_zero(x: f32) -> f32 {
    if x > 0.0 {
        1.0 / x
    } else {
        0.0
    }
}

/// Distances of segment pairs `[p1, q1, p2, q2]` on `isa` (16 pairs a block; for tests and
/// the bench).
pub fn segment_distances(isa: super::Isa, pairs: &[[[f32; 3]; 4]]) -> Vec<f32> {
    use super::lanes::LANES;
    let mut out = vec![f32::NAN; pairs.len()];
    for (chunk, out) in pairs.chunks(LANES).zip(out.chunks_mut(LANES)) {
        super::dispatch!(isa, (chunk: &[[[f32; 3]; 4]] = chunk, out: &mut [f32] = out) -> () {
            let mut v = [[F::zero(); 3]; 4];
            for l in 0..LANES {
                let pair = &chunk[l.min(chunk.len() - 1)];
                for k in 0..4 {
                    for c in 0..3 {
                        v[k][c].0[l] = pair[k][c];
                    }
                }
            }
            let [p1, q1, p2, q2] = v;
            let (d1, d2) = (sub(q1, p1), sub(q2, p2));
            let (mut ia, mut ie) = (dot(d1, d1), dot(d2, d2));
            for l in 0..LANES {
                ia.0[l] = inv_or_zero(ia.0[l]);
                ie.0[l] = inv_or_zero(ie.0[l]);
            }
            let (d, _) = segment_distance2(p1, q1, ia, p2, d2, ie);
            for (l, o) in out.iter_mut().enumerate() {
                *o = d.0[l].sqrt();
            }
        })
    }
    out
}

/// Per-link clearance of blocks of joint origins (`p_1..p_6` as [`super::FkBatch`] holds
/// them) against `wires`: per block and link the distance to the nearest wire (+∞ without
/// wires), and in the last field 1 where no link touches any wire, else 0 (`f_ob`). Links
/// are `p_i → p_{i+1}` with `p_0` the origin; `inv_a[i]` is 1/|link i|².
pub fn link_clearance(
    isa: super::Isa,
    inv_a: &[f32; crate::model::JOINTS],
    points: &[[F; 3 * crate::model::JOINTS]],
    wires: &[crate::model::Wire],
    link_radius: f64,
    safety: f64,
    out: &mut [[F; crate::model::JOINTS + 1]],
) {
    use rayon::prelude::*;
    let consts: Vec<([f32; 3], [f32; 3], f32, f32)> = wires
        .iter()
        .map(|w| {
            let d: [f64; 3] = std::array::from_fn(|c| w.to[c] - w.from[c]);
            let e = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) as f32;
            let t = (link_radius + w.radius + safety) as f32;
            (
                w.from.map(|x| x as f32),
                d.map(|x| x as f32),
                inv_or_zero(e),
                t,
            )
        })
        .collect();
    points
        .par_chunks(64)
        .zip(out.par_chunks_mut(64))
        .for_each(|(points, out)| {
            let consts = &consts[..];
            super::dispatch!(isa, (points: &[[F; 3 * crate::model::JOINTS]] = points,
                                   out: &mut [[F; crate::model::JOINTS + 1]] = out,
                                   consts: &[([f32; 3], [f32; 3], f32, f32)] = consts,
                                   inv_a: &[f32; crate::model::JOINTS] = inv_a) -> () {
                use crate::model::JOINTS;
                for (p, o) in points.iter().zip(out.iter_mut()) {
                    let mut all = [[F::zero(); 3]; JOINTS + 1];
                    for i in 0..JOINTS {
                        for c in 0..3 {
                            all[i + 1][c] = p[3 * i + c];
                        }
                    }
                    let mut free = F::splat(1.0);
                    for i in 0..JOINTS {
                        let mut best = F::splat(f32::INFINITY);
                        for &(wp, wd, inv_e, t) in consts {
                            let (d2, _) = segment_distance2(
                                all[i],
                                all[i + 1],
                                F::splat(inv_a[i]),
                                splat3(wp),
                                splat3(wd),
                                F::splat(inv_e),
                            );
                            let d = d2.sqrt();
                            free = d.lt(F::splat(t)).select(F::zero(), free);
                            best = best.min(d);
                        }
                        o[i] = best;
                    }
                    o[JOINTS] = free;
                }
            })
        });
}
