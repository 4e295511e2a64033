//! The PSO fitness (eq. 10) of one particle with its trajectory's samples in the lanes: the
//! lane twin of [`crate::model::evaluate_fitness`] (`shaders/sextic_fitness.wgsl` on the
//! device).
//!
//! A particle's K samples are nb = ⌈K/16⌉ blocks of 16 sample times, interleaved: block b
//! holds samples b, b + nb, b + 2nb, ..., so that the first block already spans the whole path.
//! Each block evaluates the six sextics, the kinematics and every link against every wire for
//! its 16 samples, and adds its joint and end-effector path increments (sample k − 1 is the
//! same lane of the block before; for block 0, the last block one lane down). A colliding
//! plan scores exactly 0 whatever the rest of its path does, so with the paper's fitness (no
//! graded penalty) a particle stops at the first block that collides: most of a young swarm
//! collides, and the first block, a quarter of the samples spread over the path, finds it.
//!
//! Links that cannot set the clearance are skipped: a link whose DH row has a = d = 0 is a
//! point, the end of a neighbouring link (the Puma's first, fifth and sixth), and that link's
//! distance to a wire is never larger, with the same threshold.

use super::fk::{points, DhLanes};
use super::geometry::{inv_or_zero, segment_distance2, splat3};
use super::lanes::{F, LANES, M};
use super::{dispatch, Isa};
use crate::model::{FitnessParams, Real, DIMS, JOINTS};
use rayon::prelude::*;

/// One wire's constants.
#[derive(Debug, Clone, Copy)]
struct WireC {
    p: [f32; 3],
    d: [f32; 3],
    inv_e: f32,
    /// r_L + r_w + r_safe.
    threshold: f32,
}

/// One scenario's fitness constants in float32.
#[derive(Debug, Clone)]
pub struct FitnessScenario {
    dh: DhLanes,
    params: FitnessParams,
    wires: Vec<WireC>,
    /// The links that can set the clearance: (index i of `p_i → p_{i+1}`, 1/|link|²).
    links: Vec<(usize, f32)>,
}

/// The result of one particle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitnessOut {
    /// f (eq. 10, plus the graded penalty when enabled).
    pub f: f32,
    /// 1 when every sample is collision-free.
    pub f_ob: u32,
    /// The smallest `distance − threshold` over the samples evaluated (all of them unless the
    /// particle stopped at its first colliding block); +∞ without wires.
    pub min_clearance: f32,
    /// Σ_i Δθ_i (rad), over the samples evaluated.
    pub sum_dtheta: f32,
    /// ΔL (cm), over the samples evaluated.
    pub path_length: f32,
}

impl FitnessScenario {
    /// The constants of `p`.
    pub fn new(p: &FitnessParams) -> FitnessScenario {
        let dh = DhLanes::new(&p.robot);
        let wires = p
            .wires
            .iter()
            .map(|w| {
                let d: [f64; 3] = std::array::from_fn(|c| w.to[c] - w.from[c]);
                WireC {
                    p: w.from.map(|x| x as f32),
                    d: d.map(|x| x as f32),
                    inv_e: inv_or_zero((d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) as f32),
                    threshold: (p.link_radius + w.radius + p.safety_margin) as f32,
                }
            })
            .collect();
        FitnessScenario {
            links: clearance_links(&dh, &p.robot),
            dh,
            wires,
            params: p.clone(),
        }
    }

    /// Its parameters.
    pub fn params(&self) -> &FitnessParams {
        &self.params
    }

    /// Counted FLOPs of one evaluation, every sample ([`super::flops::fitness`]).
    pub fn flops(&self) -> f64 {
        super::flops::fitness(
            &self.dh,
            self.params.samples,
            self.links.len(),
            self.wires.len(),
        )
    }
}

/// The links that can set the smallest clearance of an arm (see the module's doc), with their
/// 1/|link|² (0 for a point).
pub(super) fn clearance_links(dh: &DhLanes, robot: &crate::model::Robot) -> Vec<(usize, f32)> {
    let moves: Vec<bool> = (0..JOINTS).map(|i| dh.row_moves(i)).collect();
    let mut links: Vec<(usize, f32)> = (0..JOINTS)
        .filter(|&i| moves[i])
        .map(|i| {
            let r = robot.dh[i];
            (i, inv_or_zero((r.a * r.a + r.d * r.d) as f32))
        })
        .collect();
    if links.is_empty() {
        links.push((0, 0.0));
    }
    links
}

/// Per joint, the sextic of `x` in normalised time s = t/T, in a form that float32 evaluates
/// without cancellation: the quintic through the boundary conditions, `Q(s) = Σ_{k≤5} b_k
/// s^k` (b_k = a_k T^k with a_6 = 0), plus `c · (s (s − 1))³` with c = a_6 T⁶. Expanded,
/// that is [`crate::model::Sextic::new`]'s polynomial (its b₃, b₄, b₅ are Q's minus c, plus 3c, minus 3c),
/// but a_6 t⁶ and the terms that cancel it are each hundreds of radians at T = 5 s, where
/// θ is a few. Coefficients in float64, then rounded once.
fn sextics(p: &FitnessParams, x: &[f32; DIMS]) -> [([f32; 6], f32); JOINTS] {
    let tt = x[JOINTS] as f64;
    let bcs = p.boundaries();
    std::array::from_fn(|i| {
        let bc = &bcs[i];
        let (a0, a1, a2) = (bc.theta0, bc.dtheta0, 0.5 * bc.ddtheta0);
        let h = bc.theta_t - (a0 + a1 * tt + a2 * tt * tt);
        let hv = (bc.dtheta_t - (a1 + 2.0 * a2 * tt)) * tt;
        let ha = (bc.ddtheta_t - 2.0 * a2) * tt * tt;
        let b = [
            a0,
            a1 * tt,
            a2 * tt * tt,
            10.0 * h - 4.0 * hv + 0.5 * ha,
            -15.0 * h + 7.0 * hv - ha,
            6.0 * h - 3.0 * hv + 0.5 * ha,
        ];
        (b.map(|v| v as f32), (x[i] as f64 * tt.powi(6)) as f32)
    })
}

/// The fitness of one particle `x = (a_6^1..a_6^6, T)`; with `early_exit` a colliding particle
/// stops at its first colliding block when the graded penalty is off.
#[inline(always)]
pub fn particle(s: &FitnessScenario, x: &[f32; DIMS], early_exit: bool) -> FitnessOut {
    let p = &s.params;
    let k_total = p.samples;
    let joints = sextics(p, x);
    let stop_early = early_exit && p.penalty <= 0.0;
    let last = F::splat((k_total - 1) as f32);
    let inf = F::splat(f32::INFINITY);
    let mut dtheta = [F::zero(); JOINTS];
    let mut path = F::zero();
    let mut min_margin = inf;
    let mut collided = false;
    // Block b holds samples k = b + nb·l (lane l): block 0 spans the whole path at stride nb,
    // so a colliding plan is most often found in the first block. Sample k's predecessor
    // k − 1 is the same lane of block b − 1, and for block 0 lane l − 1 of the last block.
    let nb = k_total.div_ceil(LANES);
    let lane_k = F::iota() * nb as f32;
    let mut first = ([F::zero(); JOINTS], [F::zero(); 3]);
    let mut prev = first;
    for blk in 0..nb {
        let k = lane_k + blk as f32;
        let valid = k.lt(F::splat(k_total as f32));
        // s_k = t_k / T = k/(K−1); θ = Q(s) + c (s (s − 1))³.
        let sn = k / last;
        let u = sn.mul_add(sn, -sn);
        let w = u * u * u;
        let mut q = [F::zero(); JOINTS];
        for (q, (b, c)) in q.iter_mut().zip(&joints) {
            let mut acc = F::splat(b[5]);
            for j in (0..5).rev() {
                acc = acc.mul_add(sn, F::splat(b[j]));
            }
            *q = w.mul_add(F::splat(*c), acc);
        }
        let pts = points(&s.dh, &q);
        let mut all = [[F::zero(); 3]; JOINTS + 1];
        all[1..].copy_from_slice(&pts);
        let mut hit = M::none();
        for w in &s.wires {
            let (wp, wd) = (splat3(w.p), splat3(w.d));
            let inv_e = F::splat(w.inv_e);
            let mut d2 = inf;
            for &(i, inv_a) in &s.links {
                let (dist2, _) =
                    segment_distance2(all[i], all[i + 1], F::splat(inv_a), wp, wd, inv_e);
                d2 = d2.min(dist2);
            }
            let margin = d2.sqrt() - w.threshold;
            hit = hit.or(margin.lt(F::zero()));
            min_margin = valid.select(margin.min(min_margin), min_margin);
        }
        if hit.and(valid).any() {
            collided = true;
            if stop_early {
                break;
            }
        }
        let cur = (q, pts[JOINTS - 1]);
        if blk == 0 {
            first = cur;
        } else {
            add_increments(&cur, &prev, valid, &mut dtheta, &mut path);
        }
        prev = cur;
    }
    if !(collided && stop_early) {
        // Block 0 against the last block, one lane down (lane 0 is sample 0: no increment).
        let mut shifted = prev;
        for i in 0..JOINTS {
            shifted.0[i] = prev.0[i].shift_in(0.0);
        }
        for c in 0..3 {
            shifted.1[c] = prev.1[c].shift_in(0.0);
        }
        let k = lane_k;
        let step = k.gt(F::zero()).and(k.lt(F::splat(k_total as f32)));
        add_increments(&first, &shifted, step, &mut dtheta, &mut path);
    }
    let sum_dtheta = dtheta.iter().fold(0.0f32, |a, d| a + d.sum());
    let path_length = path.sum();
    let min_clearance = min_margin.min_lane();
    let cost = f32::lit(p.eta_joint) * sum_dtheta + f32::lit(p.eta_path) * path_length;
    let mut f = if collided { 0.0 } else { -1.0 / cost };
    if p.penalty > 0.0 && min_clearance < 0.0 {
        f += p.penalty as f32 * (-min_clearance);
    }
    FitnessOut {
        f,
        f_ob: u32::from(!collided),
        min_clearance,
        sum_dtheta,
        path_length,
    }
}

/// Adds the joint and end-effector increments from `prev` to `cur` (joint angles, `p_6`) in
/// the lanes of `step`.
#[inline(always)]
fn add_increments(
    cur: &([F; JOINTS], [F; 3]),
    prev: &([F; JOINTS], [F; 3]),
    step: M,
    dtheta: &mut [F; JOINTS],
    path: &mut F,
) {
    for i in 0..JOINTS {
        dtheta[i] += step.select((cur.0[i] - prev.0[i]).abs(), F::zero());
    }
    let mut g = cur.1;
    for c in 0..3 {
        g[c] = cur.1[c] - prev.1[c];
    }
    *path += step.select(super::geometry::dot(g, g).sqrt(), F::zero());
}

/// A batch of particles, each with its scenario, ready for [`Self::evaluate`].
pub struct FitnessBatch<'a> {
    /// The scenarios.
    pub scenarios: &'a [FitnessScenario],
    /// Particles per scenario: particle i plays scenario i / population.
    pub population: usize,
}

/// Particles per rayon task, at least: a plan's 200 particles make 25 tasks; large batches
/// take bigger ones, about 16 per thread ([`chunk`]), so that scheduling stays negligible.
const CHUNK: usize = 8;

/// Particles per rayon task for a batch of `n`.
fn chunk(n: usize) -> usize {
    (n / (16 * rayon::current_num_threads())).max(CHUNK)
}

impl FitnessBatch<'_> {
    /// f of every particle of `x` into `f`, on `isa` (early exit on).
    pub fn evaluate(&self, isa: Isa, x: &[[f32; DIMS]], f: &mut [f32]) {
        assert_eq!(x.len(), f.len(), "one fitness per particle");
        let pop = self.population;
        let sc = self.scenarios;
        let per = chunk(x.len());
        x.par_chunks(per)
            .zip(f.par_chunks_mut(per))
            .enumerate()
            .for_each(|(c, (x, f))| {
                let first = c * per;
                dispatch!(isa, (sc: &[FitnessScenario] = sc, pop: usize = pop, first: usize = first,
                                x: &[[f32; DIMS]] = x, f: &mut [f32] = f) -> () {
                    for (j, (x, f)) in x.iter().zip(f.iter_mut()).enumerate() {
                        *f = particle(&sc[(first + j) / pop], x, true).f;
                    }
                })
            });
    }

    /// [`FitnessBatch::evaluate`] on the calling thread alone.
    pub fn evaluate_serial(&self, isa: Isa, x: &[[f32; DIMS]], f: &mut [f32]) {
        assert_eq!(x.len(), f.len(), "one fitness per particle");
        let (sc, pop) = (self.scenarios, self.population);
        dispatch!(isa, (sc: &[FitnessScenario] = sc, pop: usize = pop,
                        x: &[[f32; DIMS]] = x, f: &mut [f32] = f) -> () {
            for (j, (x, f)) in x.iter().zip(f.iter_mut()).enumerate() {
                *f = particle(&sc[j / pop], x, true).f;
            }
        })
    }

    /// Every particle's whole result (no early exit: `min_clearance` over every sample).
    pub fn results(&self, isa: Isa, x: &[[f32; DIMS]]) -> Vec<FitnessOut> {
        let pop = self.population;
        let sc = self.scenarios;
        x.par_iter()
            .enumerate()
            .map(|(i, x)| {
                let s = &sc[i / pop];
                dispatch!(isa, (s: &FitnessScenario = s, x: &[f32; DIMS] = x) -> FitnessOut {
                    particle(s, x, false)
                })
            })
            .collect()
    }
}
