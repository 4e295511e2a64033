//! Shared helpers of the kernel tests: one device per test binary, fresh seeds, size ladders.
//!
//! Every test compares a WGSL kernel with its float64 twin in `psac::model`. Outputs are
//! poisoned with NaN before each launch (see `psac::gpu::GpuContext::poisoned_output`), so an
//! element a kernel fails to write can never pass. No adapter is a test failure, never a skip.

use psac::gpu::device::Backend;
use psac::gpu::GpuContext;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::sync::OnceLock;

/// Batch sizes every kernel is checked at: one item, one partial workgroup, many workgroups,
/// and more than 100,000 items (not a multiple of the workgroup size).
pub const SIZES: [usize; 4] = [1, 16, 1000, 100_003];

/// The device of this test binary (`PSAC_ADAPTER` picks it; default: best GPU, else software).
pub fn ctx() -> &'static GpuContext {
    backend().context().expect("the GPU path")
}

/// The same device as the training runs' backend (kernels and burn on one wgpu device).
pub fn backend() -> &'static Backend {
    static BACKEND: OnceLock<Backend> = OnceLock::new();
    BACKEND.get_or_init(|| {
        let c = GpuContext::from_env().unwrap_or_else(|e| {
            panic!("kernel tests need a wgpu adapter and found none usable: {e}")
        });
        eprintln!("adapter: {}", c.summary);
        Backend::Gpu(c)
    })
}

/// A fresh seed per run (printed; `PSAC_TEST_SEED` replays one), offset per test.
pub fn rng(test: u64) -> ChaCha8Rng {
    let base = std::env::var("PSAC_TEST_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| {
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .unwrap()
                .as_nanos() as u64
        });
    eprintln!("PSAC_TEST_SEED={base}");
    ChaCha8Rng::seed_from_u64(base ^ test.wrapping_mul(0x9E37_79B9_7F4A_7C15))
}

/// `|got − want| ≤ max(abs, rel·|want|)`, and `got` finite (a poisoned NaN fails).
pub fn close(got: f32, want: f64, abs: f64, rel: f64) -> bool {
    let g = got as f64;
    g.is_finite() && (g - want).abs() <= abs.max(rel * want.abs())
}

/// Fails with the number of mismatches and the first five when any comparison failed.
pub fn assert_no_mismatch<S: std::fmt::Debug>(bad: &[S]) {
    assert!(
        bad.is_empty(),
        "{} mismatches, first: {:?}",
        bad.len(),
        &bad[..bad.len().min(5)]
    );
}

/// `n` joint configurations uniform in (−2π, 2π)⁶.
pub fn random_configs(rng: &mut ChaCha8Rng, n: usize) -> Vec<[f32; psac::model::JOINTS]> {
    use rand::Rng;
    let tau = std::f32::consts::TAU;
    (0..n)
        .map(|_| std::array::from_fn(|_| rng.random_range(-tau..tau)))
        .collect()
}
