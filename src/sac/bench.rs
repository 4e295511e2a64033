//! A learner and a random minibatch at a config's sizes: what every timing of the update
//! (`psac bench sac`, `benches/sac.rs`) runs.

use super::{Batch, Noise, Sac, ACT};
use crate::config::Config;
use burn::tensor::{Device, Distribution, Tensor};

/// K learners at the config's sizes with minibatch `batch` (member i seeded i), and a random
/// minibatch with its noise, on `d`: what every timing of the update runs.
pub fn bench_learner(config: &Config, k: usize, batch: usize, d: &Device) -> (Sac, Batch, Noise) {
    let members = (0..k)
        .map(|i| {
            let mut m = super::config::member(config);
            m.seed = i as u64;
            m
        })
        .collect();
    let mut shape = super::config::sac_shape(config);
    shape.batch_size = batch;
    let sac = Sac::new(shape, members, d);
    let r = |s: [usize; 3]| Tensor::<3>::random(s, Distribution::Normal(0.0, 1.0), d);
    let data = Batch {
        obs: r([k, batch, config.env.observation.width()]),
        action: r([k, batch, ACT]).tanh(),
        reward: r([k, batch, 1]),
        next_obs: r([k, batch, config.env.observation.width()]),
        terminated: Tensor::zeros([k, batch, 1], d),
    };
    (sac, data, Noise::standard(k, batch, d))
}
