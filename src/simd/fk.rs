//! Forward kinematics for 16 configurations at once: the lane twin of
//! [`crate::model::Robot::kinematics`] (`shaders/fk.wgsl` on the device).
//!
//! Per joint, with the frame's columns c₀, c₁, c₂ and origin o: `Rz(θ)` turns c₀, c₁ into
//! n₀ = c₀ cos θ + c₁ sin θ and n₁ = c₁ cos θ − c₀ sin θ; the origin moves by a·n₀ + d·c₂;
//! `Rx(α)` turns n₁, c₂ into n₁ cos α + c₂ sin α and c₂ cos α − n₁ sin α. Joints after the last
//! DH row with a non-zero `a` or `d` move no joint origin, so they are not computed.

use super::lanes::{F, LANES};
use super::{dispatch, Isa};
use crate::model::{Robot, JOINTS};
use rayon::prelude::*;

/// A 3-vector of lanes.
pub type V = [F; 3];

/// One DH row's constants in float32.
#[derive(Debug, Clone, Copy)]
struct Row {
    sa: f32,
    ca: f32,
    a: f32,
    d: f32,
    offset: f32,
}

/// A robot's DH table as the lane kernels use it.
#[derive(Debug, Clone)]
pub struct DhLanes {
    rows: [Row; JOINTS],
    /// Rows `0..moving` move some joint origin; later rows only turn the last frame.
    moving: usize,
}

impl DhLanes {
    /// The table of `robot`, sines and cosines of the twists taken in float64.
    pub fn new(robot: &Robot) -> DhLanes {
        let rows = robot.dh.map(|r| Row {
            sa: r.alpha.sin() as f32,
            ca: r.alpha.cos() as f32,
            a: r.a as f32,
            d: r.d as f32,
            offset: r.offset as f32,
        });
        let moving = (0..JOINTS)
            .rev()
            .find(|&i| rows[i].a != 0.0 || rows[i].d != 0.0)
            .map_or(0, |i| i + 1);
        DhLanes { rows, moving }
    }

    /// Rows `0..moving()` move some joint origin; later rows only turn the last frame.
    pub fn moving(&self) -> usize {
        self.moving
    }

    /// Whether DH row `i` moves the origin: `p_{i+1} ≠ p_i` in general.
    pub fn row_moves(&self, i: usize) -> bool {
        self.rows[i].a != 0.0 || self.rows[i].d != 0.0
    }
}

/// Joint origins `p_1..p_6` of 16 configurations (`p_0` is the origin).
#[inline(always)]
pub fn points(dh: &DhLanes, q: &[F; JOINTS]) -> [V; JOINTS] {
    let (zero, one) = (F::zero(), F::splat(1.0));
    let mut c0 = [one, zero, zero];
    let mut c1 = [zero, one, zero];
    let mut c2 = [zero, zero, one];
    let mut o = [zero, zero, zero];
    let mut p = [o; JOINTS];
    for i in 0..JOINTS {
        if i < dh.moving {
            let r = dh.rows[i];
            let (s, c) = (q[i] + r.offset).sin_cos();
            let (sa, ca) = (F::splat(r.sa), F::splat(r.ca));
            let (a, d) = (F::splat(r.a), F::splat(r.d));
            if i == 0 {
                // From the base frame (the identity) directly.
                let n0 = [c, s, zero];
                let n1 = [-s, c, zero];
                o = [a * c, a * s, d];
                c0 = n0;
                c1 = [n1[0] * ca, n1[1] * ca, sa];
                c2 = [-(n1[0] * sa), -(n1[1] * sa), ca];
            } else {
                let mut n0 = c0;
                let mut n1 = c1;
                for k in 0..3 {
                    n0[k] = c0[k].mul_add(c, c1[k] * s);
                    n1[k] = c1[k].mul_add(c, -(c0[k] * s));
                }
                for k in 0..3 {
                    o[k] = n0[k].mul_add(a, c2[k].mul_add(d, o[k]));
                    let new_c1 = n1[k].mul_add(ca, c2[k] * sa);
                    c2[k] = c2[k].mul_add(ca, -(n1[k] * sa));
                    c1[k] = new_c1;
                }
                c0 = n0;
            }
        }
        p[i] = o;
    }
    p
}

/// A batch of configurations in blocks of 16 and their joint origins, ready for [`fk`].
#[derive(Debug, Clone)]
pub struct FkBatch {
    /// Configurations: per block, joint j's 16 angles.
    pub q: Vec<[F; JOINTS]>,
    /// Joint origins: per block, `p_{i+1}`'s coordinate c at field `3 i + c`.
    pub points: Vec<[F; 3 * JOINTS]>,
    /// Configurations in the batch (the last block's lanes past it are padding).
    pub len: usize,
}

impl FkBatch {
    /// The configurations `q`, packed (the padding repeats the last one).
    pub fn pack(q: &[[f32; JOINTS]]) -> FkBatch {
        let blocks = q.len().div_ceil(LANES);
        let mut out = vec![[F::zero(); JOINTS]; blocks];
        for (b, block) in out.iter_mut().enumerate() {
            for l in 0..LANES {
                let item = &q[(b * LANES + l).min(q.len().saturating_sub(1))];
                for j in 0..JOINTS {
                    block[j].0[l] = item[j];
                }
            }
        }
        FkBatch {
            points: vec![[F::splat(f32::NAN); 3 * JOINTS]; blocks],
            q: out,
            len: q.len(),
        }
    }

    /// Joint origins `p_0..p_6` of item `i` (after [`fk`]).
    pub fn points_of(&self, i: usize) -> [[f32; 3]; JOINTS + 1] {
        let (b, l) = (i / LANES, i % LANES);
        let mut out = [[0.0; 3]; JOINTS + 1];
        for (k, p) in out.iter_mut().skip(1).enumerate() {
            *p = std::array::from_fn(|c| self.points[b][3 * k + c].0[l]);
        }
        out
    }
}

/// Blocks per rayon task.
const CHUNK: usize = 64;

/// The joint origins of every configuration of `batch`, on `isa`, rayon over chunks of blocks.
pub fn fk(isa: Isa, dh: &DhLanes, batch: &mut FkBatch) {
    batch
        .q
        .par_chunks(CHUNK)
        .zip(batch.points.par_chunks_mut(CHUNK))
        .for_each(|(q, out)| {
            dispatch!(isa, (dh: &DhLanes = dh, q: &[[F; JOINTS]] = q, out: &mut [[F; 3 * JOINTS]] = out) -> () {
                fk_blocks(dh, q, out)
            })
        });
}

/// [`fk`] on the calling thread alone.
pub fn fk_serial(isa: Isa, dh: &DhLanes, batch: &mut FkBatch) {
    let (q, out) = (&batch.q[..], &mut batch.points[..]);
    dispatch!(isa, (dh: &DhLanes = dh, q: &[[F; JOINTS]] = q, out: &mut [[F; 3 * JOINTS]] = out) -> () {
        fk_blocks(dh, q, out)
    })
}

#[inline(always)]
fn fk_blocks(dh: &DhLanes, q: &[[F; JOINTS]], out: &mut [[F; 3 * JOINTS]]) {
    for (q, out) in q.iter().zip(out.iter_mut()) {
        let p = points(dh, q);
        for i in 0..JOINTS {
            for c in 0..3 {
                out[3 * i + c] = p[i][c];
            }
        }
    }
}
