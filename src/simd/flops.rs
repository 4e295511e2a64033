//! The counted FLOP model of the lane kernels, and this machine's measured float32 FMA peak,
//! so that the bench can say how much of the cores a kernel uses.
//!
//! Counting: every arithmetic lane operation of the kernel bodies as written (an FMA counts
//! 2; add, multiply, divide, square root, min, max, abs and round count 1; compares, selects
//! and loads count 0). The numbers below are read off the code in `fk.rs`, `geometry.rs`,
//! `fitness.rs` and `env.rs`; the fitness counts every sample (no early exit), so a swarm's
//! effective rate is at most this.

use super::fk::DhLanes;
use super::Isa;
use rayon::prelude::*;

/// `sin_cos` of one lane: 1 mul, 1 round, 3 FMA reductions, z = y², 2 + 1 FMA and a mul for
/// sin, 3 FMA and a mul for cos.
pub const SIN_COS: f64 = 1.0 + 1.0 + 6.0 + 1.0 + 5.0 + 2.0 + 1.0 + 6.0 + 1.0 + 1.0;

/// One joint after the first: θ + offset, sin_cos, n₀ and n₁ (3 × (mul + FMA) each), the
/// origin (3 × 2 FMA), the twist (c₁ and c₂: 3 × (mul + FMA) each).
pub const JOINT: f64 = 1.0 + SIN_COS + 9.0 + 9.0 + 12.0 + 9.0 + 9.0;

/// The first joint (from the identity): θ + offset, sin_cos, origin 2 mul, c₁ 2 mul, c₂ 2 mul.
pub const FIRST_JOINT: f64 = 1.0 + SIN_COS + 6.0;

/// One segment–segment distance²: two differences (6), five dots (5 × 5), a cross (9), bf −
/// ce (3), s₀ (div + clamp), t and s (FMA, mul, clamp each), the gap (6 FMA) and its dot.
pub const SEGMENT: f64 = 6.0 + 25.0 + 9.0 + 3.0 + 3.0 + 5.0 + 5.0 + 12.0 + 5.0;

/// FLOPs of the kinematics of one configuration on `dh` (joints that move no origin are not
/// computed).
pub fn fk(dh: &DhLanes) -> f64 {
    match dh.moving() {
        0 => 0.0,
        m => FIRST_JOINT + (m - 1) as f64 * JOINT,
    }
}

/// FLOPs of one fitness evaluation with `samples` samples, `links` links checked against
/// `wires` wires, on `dh`: per sample the time (2), six degree-6 Horner sextics (6 × 6 FMA),
/// the kinematics, the link–wire distances with their minimum, per wire a square root and
/// the margin, the joint increments (6 × sub, abs, add) and the end-effector step (3 sub, a
/// dot, sqrt, add).
pub fn fitness(dh: &DhLanes, samples: usize, links: usize, wires: usize) -> f64 {
    let per_wire = links as f64 * (SEGMENT + 1.0) + 3.0;
    samples as f64 * (2.0 + 72.0 + fk(dh) + wires as f64 * per_wire + 18.0 + 10.0)
}

/// FLOPs of one env step with `links` distinct links against `wires` wires: the action
/// (clamp 2 + FMA per joint), the kinematics, per link and wire the distance², its root, the
/// margin, two minima; per link the root of the distance and the cap; the reward (per joint
/// 2 sub, FMA, abs, div, div, clamp 2, FMA, mul, add; then the root of the goal error and
/// R_o's select-add).
pub fn env(dh: &DhLanes, links: usize, wires: usize) -> f64 {
    6.0 * 4.0 + fk(dh) + (links * wires) as f64 * (SEGMENT + 4.0) + 6.0 * 2.0 + 6.0 * 13.0 + 2.0
}

/// Eight independent FMA chains of `width` lanes for `iterations` steps on `isa` (written with
/// `std::arch` intrinsics: a measurement of the hardware, not of the compiler); FLOPs done.
fn chains(isa: Isa, iterations: usize) -> f64 {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::*;
        #[target_feature(enable = "avx512f")]
        unsafe fn avx512(n: usize) -> f32 {
            let m = _mm512_set1_ps(std::hint::black_box(0.999_999_9));
            let a = _mm512_set1_ps(std::hint::black_box(1e-7));
            let mut c = [_mm512_set1_ps(1.0); 8];
            for _ in 0..n {
                for x in c.iter_mut() {
                    *x = _mm512_fmadd_ps(*x, m, a);
                }
            }
            let mut s = _mm512_setzero_ps();
            for x in c {
                s = _mm512_add_ps(s, x);
            }
            _mm512_reduce_add_ps(s)
        }
        #[target_feature(enable = "avx2,fma")]
        unsafe fn avx2(n: usize) -> f32 {
            let m = _mm256_set1_ps(std::hint::black_box(0.999_999_9));
            let a = _mm256_set1_ps(std::hint::black_box(1e-7));
            let mut c = [_mm256_set1_ps(1.0); 8];
            for _ in 0..n {
                for x in c.iter_mut() {
                    *x = _mm256_fmadd_ps(*x, m, a);
                }
            }
            let mut out = [0.0f32; 8];
            let mut s = _mm256_setzero_ps();
            for x in c {
                s = _mm256_add_ps(s, x);
            }
            _mm256_storeu_ps(out.as_mut_ptr(), s);
            out.iter().sum()
        }
        match isa {
            // SAFETY: the arms run only where the CPU has the features.
            Isa::Avx512 if isa.is_available() => {
                std::hint::black_box(unsafe { avx512(iterations) });
                return (iterations * 8 * 16 * 2) as f64;
            }
            Isa::Avx2 if isa.is_available() => {
                std::hint::black_box(unsafe { avx2(iterations) });
                return (iterations * 8 * 8 * 2) as f64;
            }
            _ => {}
        }
    }
    let _ = isa;
    let (m, a) = std::hint::black_box((0.999_999_9f32, 1e-7f32));
    let mut c = [1.0f32; 8];
    for _ in 0..iterations {
        for x in c.iter_mut() {
            *x = *x * m + a;
        }
    }
    std::hint::black_box(c);
    (iterations * 8 * 2) as f64
}

/// This machine's float32 FMA peak on `isa` with every rayon thread busy (GFLOP/s): each
/// thread runs independent FMA chains for about `seconds`.
pub fn measured_peak(isa: Isa, seconds: f64) -> f64 {
    const ITER: usize = 1 << 16;
    let threads = rayon::current_num_threads();
    let t0 = std::time::Instant::now();
    let mut flops = 0.0;
    while t0.elapsed().as_secs_f64() < seconds || flops == 0.0 {
        flops += (0..threads)
            .into_par_iter()
            .map(|_| chains(isa, std::hint::black_box(ITER)))
            .sum::<f64>();
    }
    flops / t0.elapsed().as_secs_f64() / 1e9
}
