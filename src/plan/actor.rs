//! An exported policy's mean action, on the host in plain float32: the same features and
//! network as [`crate::sac::Sac::act`] with no noise (`tanh(μ)`), one observation at a time
//! and without a tensor library in the loop, so that a rollout of a whole path costs the
//! network's arithmetic and nothing else.

use crate::model::{JOINTS, MARGIN_GRADIENT, OBS, WIRE_VECTORS};
use crate::sac::{Sac, ACT};
use crate::simd::Isa;

/// One layer: `y = x W + b`, `W` row-major `[inputs, outputs]`.
#[derive(Debug, Clone)]
struct Layer {
    inputs: usize,
    outputs: usize,
    w: Vec<f32>,
    b: Vec<f32>,
}

/// Member 0's actor of a learner, copied to the host.
#[derive(Debug, Clone)]
pub struct HostActor {
    width: usize,
    input_map: Vec<f32>,
    clearance: Option<(f32, f32)>,
    wire_range: Option<f32>,
    layers: Vec<Layer>,
    isa: Isa,
}

fn host(t: &burn::tensor::Tensor<3>) -> Vec<f32> {
    t.clone()
        .narrow(0, 0, 1)
        .into_data()
        .try_into_vec()
        .expect("float32 tensor")
}

impl HostActor {
    /// Member 0's actor of `sac` (a loaded policy, or a run's learner).
    pub fn of(sac: &Sac) -> HostActor {
        let layers = sac
            .actor
            .weights
            .iter()
            .zip(&sac.actor.biases)
            .map(|(w, b)| {
                let [_, inputs, outputs] = w.dims();
                Layer {
                    inputs,
                    outputs,
                    w: host(w),
                    b: host(b),
                }
            })
            .collect();
        HostActor {
            width: sac.shape.obs_width,
            input_map: sac.shape.input_map.clone(),
            clearance: sac.shape.clearance,
            wire_range: sac.shape.wire_range,
            layers,
            isa: Isa::detect(),
        }
    }

    /// Values per observation.
    pub fn obs_width(&self) -> usize {
        self.width
    }

    /// The fixed linear map of the observation, row-major `[w, w]`.
    pub fn input_map(&self) -> &[f32] {
        &self.input_map
    }

    /// The clearance feature's threshold and cap (cm), when the policy uses it.
    pub fn clearance(&self) -> Option<(f32, f32)> {
        self.clearance
    }

    /// The wire features' range (cm), when the policy uses them.
    pub fn wire_range(&self) -> Option<f32> {
        self.wire_range
    }

    /// Each layer's weights (row-major `[inputs, outputs]`) and biases, first to last; ReLU
    /// between layers, the first 6 outputs of the last are `μ`.
    pub fn layers(&self) -> impl Iterator<Item = (usize, usize, &[f32], &[f32])> {
        self.layers
            .iter()
            .map(|l| (l.inputs, l.outputs, l.w.as_slice(), l.b.as_slice()))
    }

    /// [`HostActor::act`] of each row of `obs` (`[rows, w]` row-major) into `out`
    /// (`[rows, 6]`), rows in parallel.
    pub fn act_rows(&self, obs: &[f32], out: &mut [f32]) {
        use rayon::prelude::*;
        assert_eq!(obs.len() % self.width, 0, "whole observations");
        assert_eq!(
            obs.len() / self.width * ACT,
            out.len(),
            "one action per observation"
        );
        out.par_chunks_mut(ACT)
            .zip(obs.par_chunks(self.width))
            .for_each(|(a, o)| a.copy_from_slice(&self.act(o)));
    }

    /// The network's input features of one observation (see `Sac::features`), in float64.
    #[inline(always)]
    fn features(&self, obs: &[f32], out: &mut Vec<f64>) {
        let w = self.width;
        out.clear();
        out.resize(w, 0.0);
        for (r, &o) in obs.iter().enumerate() {
            let row = &self.input_map[r * w..(r + 1) * w];
            for (y, &m) in out.iter_mut().zip(row) {
                *y += o as f64 * m as f64;
            }
        }
        let obs64 = |k: usize| obs[k] as f64;
        if let Some(range) = self.wire_range.filter(|_| w > OBS) {
            let range = range as f64;
            let near = |x: f64| (1.0 - x / range).clamp(0.0, 1.0);
            let mut shortest = f64::INFINITY;
            for i in 0..JOINTS {
                let v: [f64; 3] = std::array::from_fn(|c| obs64(OBS + 3 * i + c));
                let len = v.iter().map(|x| x * x).sum::<f64>().sqrt();
                shortest = shortest.min(len);
                for c in 0..3 {
                    out[OBS + 3 * i + c] = v[c] / (len + 1e-6) * near(len);
                }
            }
            if w > OBS + WIRE_VECTORS {
                let g: Vec<f64> = (0..MARGIN_GRADIENT)
                    .map(|j| obs64(OBS + WIRE_VECTORS + j))
                    .collect();
                let len = g.iter().map(|x| x * x).sum::<f64>().sqrt();
                for (j, &gj) in g.iter().enumerate() {
                    out[OBS + WIRE_VECTORS + j] = gj / (len + 1e-6) * near(shortest);
                }
            }
        }
        if let Some((threshold, cap)) = self.clearance {
            let (threshold, cap) = (threshold as f64, cap as f64);
            for (y, &o) in out[3 * JOINTS..OBS].iter_mut().zip(&obs[3 * JOINTS..OBS]) {
                *y = (o as f64 - threshold).clamp(0.0, cap) / cap;
            }
        }
    }

    /// The mean action `tanh(μ)` of one observation (its width: [`HostActor::obs_width`]).
    /// The features, the layers' sums and activations are float64 (of the float32 weights
    /// and observation, exactly), so the result is the network's to about 1e-7 whatever the
    /// order of summation, and any other faithful evaluation (an ONNX runtime's, in float64)
    /// agrees with it to that; in float32, sums in two orders differ by up to ~4e-5 in the
    /// action (the trained networks amplify rounding: pre-activations reach hundreds).
    /// Compiled for the widest instruction set this CPU runs (`crate::simd::dispatch`: the
    /// same operations in each build, so the same results).
    pub fn act(&self, obs: &[f32]) -> [f32; ACT] {
        assert_eq!(obs.len(), self.width, "an observation's width");
        crate::simd::dispatch!(self.isa, (actor: &HostActor = self, obs: &[f32] = obs) -> [f32; ACT] {
            actor.mean_action(obs)
        })
    }

    /// [`HostActor::act`]'s body, inlined into each build.
    #[inline(always)]
    fn mean_action(&self, obs: &[f32]) -> [f32; ACT] {
        let mut x = Vec::with_capacity(self.width);
        self.features(obs, &mut x);
        let mut y: Vec<f64> = Vec::new();
        let last = self.layers.len() - 1;
        for (l, layer) in self.layers.iter().enumerate() {
            y.clear();
            y.extend(layer.b.iter().map(|&b| b as f64));
            for (i, &xi) in x.iter().enumerate().take(layer.inputs) {
                if xi == 0.0 {
                    continue;
                }
                let row = &layer.w[i * layer.outputs..(i + 1) * layer.outputs];
                for (acc, &wv) in y.iter_mut().zip(row) {
                    *acc += xi * wv as f64;
                }
            }
            if l < last {
                for v in y.iter_mut() {
                    *v = v.max(0.0);
                }
            }
            std::mem::swap(&mut x, &mut y);
        }
        std::array::from_fn(|j| x[j].tanh() as f32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::sac::config::{member, sac_shape};
    use burn::tensor::{Device, Tensor, TensorData};
    use rand::{Rng, SeedableRng};

    /// The host actor's mean action is the learner's `act` without noise, to float32
    /// rounding, for every observation kind and feature transform.
    #[test]
    fn matches_the_learners_mean_action() {
        let cases: [&[&str]; 4] = [
            &[],
            &["sac.clearance_feature=true"],
            &["env.observation=\"extended\"", "sac.wire_feature_range=10"],
            &[
                "env.observation=\"gradient\"",
                "sac.wire_feature_range=10",
                "sac.clearance_feature=true",
            ],
        ];
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for sets in cases {
            let mut sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
            sets.push("sac.hidden=[64,48]".into());
            let c = Config::load(None, &sets).unwrap();
            let device = Device::flex();
            let sac = Sac::new(sac_shape(&c), vec![member(&c)], &device);
            let actor = HostActor::of(&sac);
            let w = actor.obs_width();
            let n = 200;
            let obs: Vec<f32> = (0..n * w)
                .map(|k| match k % w {
                    0..18 => rng.random_range(-3.0..3.0),
                    18..30 => rng.random_range(0.0..40.0),
                    _ => rng.random_range(-20.0..20.0),
                })
                .collect();
            let x = Tensor::<3>::from_data(TensorData::new(obs.clone(), [1, n, w]), &device);
            let want: Vec<f32> = sac.act(x, None).into_data().try_into_vec().unwrap();
            for i in 0..n {
                let got = actor.act(&obs[i * w..(i + 1) * w]);
                for j in 0..ACT {
                    let e = (got[j] - want[i * ACT + j]).abs();
                    assert!(
                        e < 1e-5,
                        "{sets:?} obs {i} joint {j}: {} vs {}",
                        got[j],
                        want[i * ACT + j]
                    );
                }
            }
        }
    }
}
