//! The vectorised CPU engine: forward kinematics, link–wire clearance, the sextic fitness and
//! the environment step computed for [`LANES`] items at once, in float32, structure of arrays.
//!
//! How it is built. Every kernel body is ordinary Rust over the lane type [`F`] (16 float32
//! lanes, each operation a loop over the lanes, always inlined), written once. [`Isa`] compiles
//! that body three times with `#[target_feature]`: AVX-512 (one zmm instruction per operation),
//! AVX2 + FMA (two ymm), and the portable build (whatever the target guarantees: SSE2 on
//! x86-64, NEON on aarch64), and picks the best one the CPU has at run time. The choice of
//! tools: `std::arch`'s feature detection and `#[target_feature]` are what `multiversion` and
//! `pulp` generate underneath; doing it directly keeps one body per kernel (pulp's dispatch
//! wants a trait impl per kernel and its own vector API, and inlines closures only by luck)
//! and lets a test force each target, which `multiversion`'s cached dispatcher does not.
//!
//! Every lane computes the same IEEE operations in the same order whatever the target (fused
//! multiply-adds are explicit, nothing is reassociated, reductions run in lane order), so the
//! three builds agree bit for bit; the tests check that, and each against the float64 model.
//!
//! Layout. A batch is a slice of blocks, a block is `[F; W]`: W fields of 16 items each (for
//! kinematics 6 joint angles in, 21 point coordinates out). The last block of a batch whose
//! size is not a multiple of 16 is padded: its lanes past the end compute on copies of the
//! last item and are never read back.

// Lane loops index several arrays by the lane on purpose: that is what vectorises.
#![allow(clippy::needless_range_loop)]

pub mod fitness;
pub mod fk;
pub mod flops;
pub mod geometry;
pub mod lanes;

pub use fitness::{FitnessBatch, FitnessScenario};
pub use fk::{DhLanes, FkBatch};
pub use lanes::{F, LANES};

/// An instruction set a kernel body is compiled for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Isa {
    /// AVX-512 (F, VL, DQ, BW) with FMA: 16 float32 lanes per instruction.
    Avx512,
    /// AVX2 with FMA: 8 float32 lanes per instruction.
    Avx2,
    /// The target's baseline (SSE2 on x86-64, NEON on aarch64).
    Portable,
}

impl Isa {
    /// The instruction set the engine runs on: the one `PSAC_SIMD` names (`avx512`, `avx2`,
    /// `portable`) when it is set and available, else the faster of AVX-512 and AVX2 on this
    /// CPU, timed once per process on a small fitness batch (about a millisecond each). Wider
    /// is not always faster: where AVX-512 runs as two 256-bit halves (AMD Zen 4) the AVX2
    /// build evaluates the fitness faster. Every target computes the same bits, so the choice
    /// changes speed only.
    pub fn detect() -> Isa {
        static CHOSEN: std::sync::OnceLock<Isa> = std::sync::OnceLock::new();
        *CHOSEN.get_or_init(|| Isa::named().unwrap_or_else(|| fastest(&Isa::available())))
    }

    /// The instruction set for kinematics batches ([`fk::fk`]): `PSAC_SIMD` when set, else
    /// the faster of AVX-512 and AVX2 on this CPU for forward kinematics alone, timed once per
    /// process (a kernel with no masks, where AVX-512's 32 registers pay off).
    pub fn for_kinematics() -> Isa {
        static CHOSEN: std::sync::OnceLock<Isa> = std::sync::OnceLock::new();
        *CHOSEN.get_or_init(|| Isa::named().unwrap_or_else(|| fastest_fk(&Isa::available())))
    }

    /// The instruction set `PSAC_SIMD` names, when it names one this CPU runs.
    fn named() -> Option<Isa> {
        let name = std::env::var("PSAC_SIMD").ok()?;
        Isa::from_name(&name).filter(|i| i.is_available())
    }

    /// Every instruction set this CPU runs, best first (always ends with `Portable`).
    pub fn available() -> Vec<Isa> {
        [Isa::Avx512, Isa::Avx2, Isa::Portable]
            .into_iter()
            .filter(|i| i.is_available())
            .collect()
    }

    /// Whether this CPU runs it.
    pub fn is_available(self) -> bool {
        match self {
            Isa::Portable => true,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => {
                std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx512vl")
                    && std::arch::is_x86_feature_detected!("avx512dq")
                    && std::arch::is_x86_feature_detected!("avx512bw")
                    && std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
            }
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
            }
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// Its name (`avx512`, `avx2`, `portable`).
    pub fn name(self) -> &'static str {
        match self {
            Isa::Avx512 => "avx512",
            Isa::Avx2 => "avx2",
            Isa::Portable => "portable",
        }
    }

    /// The instruction set of a name, if it is one.
    pub fn from_name(name: &str) -> Option<Isa> {
        [Isa::Avx512, Isa::Avx2, Isa::Portable]
            .into_iter()
            .find(|i| i.name() == name)
    }
}

/// The fastest vector target among `isas` (best first, ending with the portable build) at
/// `run`, each timed three times and its best time kept; the first of `isas` where there is
/// no choice.
fn fastest_at(isas: &[Isa], mut run: impl FnMut(Isa)) -> Isa {
    let vector: Vec<Isa> = isas
        .iter()
        .copied()
        .filter(|i| *i != Isa::Portable)
        .collect();
    if vector.len() < 2 {
        return isas[0];
    }
    let mut best = (std::time::Duration::MAX, isas[0]);
    for isa in vector {
        for _ in 0..3 {
            let t = std::time::Instant::now();
            run(isa);
            if t.elapsed() < best.0 {
                best = (t.elapsed(), isa);
            }
        }
    }
    best.1
}

/// The fastest of `isas` on the paper scenario's fitness of 64 particles.
fn fastest(isas: &[Isa]) -> Isa {
    let p = crate::config::Config::default().fitness_params();
    let scenario = [FitnessScenario::new(&p)];
    let x: Vec<[f32; crate::model::DIMS]> = (0..64)
        .map(|i| {
            let mut x = [0.0f32; crate::model::DIMS];
            for (d, v) in x.iter_mut().enumerate().take(crate::model::JOINTS) {
                *v = ((i * 7 + d * 3) % 11) as f32 * 0.002 - 0.01;
            }
            x[crate::model::JOINTS] = 2.0 + (i % 7) as f32 * 0.4;
            x
        })
        .collect();
    let batch = FitnessBatch {
        scenarios: &scenario,
        population: x.len(),
    };
    let mut f = vec![0.0f32; x.len()];
    fastest_at(isas, |isa| batch.evaluate_serial(isa, &x, &mut f))
}

/// The fastest of `isas` on forward kinematics of 4096 configurations.
fn fastest_fk(isas: &[Isa]) -> Isa {
    let dh = DhLanes::new(&crate::model::Robot::puma560());
    let q: Vec<[f32; crate::model::JOINTS]> = (0..4096)
        .map(|i| std::array::from_fn(|j| ((i * 13 + j * 5) % 97) as f32 * 0.06 - 3.0))
        .collect();
    let mut batch = FkBatch::pack(&q);
    fastest_at(isas, |isa| fk::fk_serial(isa, &dh, &mut batch))
}

/// Runs a kernel body compiled for an instruction set. The body is written once, as a
/// function: `dispatch!(isa, (a: &A = a_value, b: &mut B = b_value) -> R { body })`, and
/// the macro defines it three times, behind `#[target_feature]` for AVX-512 and for AVX2 +
/// FMA and as is for the portable build, so that the `#[inline(always)]` lane code it calls
/// is compiled for that target (a closure would not do: closures are inlined into a
/// `#[target_feature]` function only when the optimiser chooses to). An `Isa` that this CPU
/// does not run falls back to the portable build (callers choose among [`Isa::available`]).
macro_rules! dispatch {
    ($isa:expr, ($($arg:ident : $ty:ty = $val:expr),* $(,)?) -> $ret:ty $body:block) => {{
        fn portable($($arg: $ty),*) -> $ret $body
        #[cfg(target_arch = "x86_64")]
        {
            #[target_feature(enable = "avx512f,avx512vl,avx512dq,avx512bw,avx2,fma")]
            unsafe fn avx512($($arg: $ty),*) -> $ret $body
            #[target_feature(enable = "avx2,fma")]
            unsafe fn avx2($($arg: $ty),*) -> $ret $body
            match $isa {
                $crate::simd::Isa::Avx512 if $crate::simd::Isa::Avx512.is_available() => {
                    // SAFETY: this CPU runs AVX-512 (checked on this arm).
                    unsafe { avx512($($val),*) }
                }
                $crate::simd::Isa::Avx2 if $crate::simd::Isa::Avx2.is_available() => {
                    // SAFETY: this CPU runs AVX2 and FMA (checked on this arm).
                    unsafe { avx2($($val),*) }
                }
                _ => portable($($val),*),
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            let _ = $isa;
            portable($($val),*)
        }
    }};
}
pub(crate) use dispatch;
