//! Where the training loop's random draws come from: the device's own generator (burn's
//! `Tensor::random`, the default), or one seeded host generator for the whole process
//! ([`draw_on_host`]), so that two backends can be run draw for draw and compared (the
//! device-loop-vs-flex test). The choice is per thread (tests run side by side), and the host
//! source uploads every draw: it is for tests, not speed.

use burn::tensor::{Device, Distribution, Tensor, TensorData};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::cell::RefCell;

thread_local! {
    static HOST: RefCell<Option<ChaCha8Rng>> = const { RefCell::new(None) };
}

/// From now on, this thread draws on the host from a generator seeded with `seed` (and
/// reseeded wherever the loop reseeds the device).
pub fn draw_on_host(seed: u64) {
    HOST.with_borrow_mut(|h| *h = Some(ChaCha8Rng::seed_from_u64(seed)));
}

/// Back to the device's generator (the default).
pub fn draw_on_device() {
    HOST.with_borrow_mut(|h| *h = None);
}

/// Seeds the source in use: the device's generator, or the host one when drawing on the host.
pub fn reseed(device: &Device, seed: u64) {
    HOST.with_borrow_mut(|h| match h.as_mut() {
        Some(r) => *r = ChaCha8Rng::seed_from_u64(seed),
        None => device.seed(seed),
    })
}

/// `Tensor::random`, from the source in use.
pub fn random<const D: usize>(
    shape: [usize; D],
    distribution: Distribution,
    device: &Device,
) -> Tensor<D> {
    let n: usize = shape.iter().product();
    let host = HOST.with_borrow_mut(|h| h.as_mut().map(|r| host_draws(r, n, distribution)));
    match host {
        Some(v) => Tensor::from_data(TensorData::new(v, shape), device),
        None => Tensor::random(shape, distribution, device),
    }
}

fn host_draws(r: &mut ChaCha8Rng, n: usize, distribution: Distribution) -> Vec<f32> {
    let uniform = |r: &mut ChaCha8Rng, lo: f64, hi: f64| lo + (hi - lo) * r.random::<f64>();
    (0..n)
        .map(|_| match distribution {
            Distribution::Default => uniform(r, 0.0, 1.0) as f32,
            Distribution::Uniform(lo, hi) => uniform(r, lo, hi) as f32,
            Distribution::Normal(mean, std) => {
                // Box–Muller: u1 in (0, 1], so the log is finite.
                let u1 = 1.0 - r.random::<f64>();
                let u2: f64 = r.random();
                let z = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
                (mean + std * z) as f32
            }
            Distribution::Bernoulli(p) => f32::from(r.random::<f64>() < p),
        })
        .collect()
}
