//! `psac bench`: the whole engine on this machine and adapter, each figure beside its CPU
//! baseline measured in the same process: the kernels (`psac bench kernels`, `kernels.rs`),
//! the device swarm (`bench pso`, `pso.rs`), the env (`bench env`, `env.rs`), the learner
//! (`bench sac`, in [`sac`], with the PyTorch peer under `--peer`) and the full training loop
//! (`engine.rs`, with what `psac bench` alone measures); the command line's side is [`command`].
//!
//! Kernel GPU times are from submit to results available on the host (upload, dispatch, poll
//! and read-back: `end_to_end`), and for the kernel alone on data already on the device
//! (`kernel_only`: submit and poll). Each figure is the median of repeated runs after a warm-up.

pub mod command;
mod engine;
mod env;
mod kernels;
pub mod peers;
mod pso;
pub mod sac;

pub use engine::bench_engine;
pub use env::{bench_env, EnvReport};
pub use kernels::{bench_kernels, KernelReport};
pub use pso::bench_pso;
pub use sac::{bench_sac, SacBench};

use std::time::Instant;

/// Median seconds of `f` over repeated runs (a warm-up first, unless one run takes > 1 s).
fn time_it(mut f: impl FnMut()) -> f64 {
    let t = Instant::now();
    f();
    let first = t.elapsed().as_secs_f64();
    let mut samples = Vec::new();
    if first > 1.0 {
        samples.push(first);
    }
    let start = Instant::now();
    while samples.len() < 3 || (start.elapsed().as_secs_f64() < 0.5 && samples.len() < 20) {
        let t = Instant::now();
        f();
        samples.push(t.elapsed().as_secs_f64());
        if first > 1.0 && samples.len() >= 2 {
            break;
        }
    }
    samples.sort_by(f64::total_cmp);
    samples[samples.len() / 2]
}

/// Deterministic pseudo-random numbers for bench inputs (splitmix64).
fn uniform(seed: &mut u64, lo: f64, hi: f64) -> f64 {
    *seed = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *seed;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    lo + (hi - lo) * (z >> 11) as f64 / (1u64 << 53) as f64
}
