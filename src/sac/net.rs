//! A batch of independent multilayer perceptrons: member m's layer l is `x ↦ x W[m] + b[m]`,
//! with `W: [M, in, out]` and `b: [M, 1, out]`, so M networks run as one batched matmul per
//! layer. ReLU between layers, none after the last.
//!
//! Parameters are plain tensors (no autodiff); [`Mlp::tracked`] wraps them as autodiff leaves
//! for one update, so targets and acting never build a graph.

use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor, TensorData};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// M perceptrons of the same shape.
#[derive(Clone, Debug, Default)]
pub struct Mlp {
    /// Weights, `[M, in, out]` per layer.
    pub weights: Vec<Tensor<3>>,
    /// Biases, `[M, 1, out]` per layer.
    pub biases: Vec<Tensor<3>>,
}

impl Mlp {
    /// Layer widths `sizes = [in, h1, ..., out]`; member m initialised from `seeds[m]` like
    /// PyTorch's `nn.Linear` (weights and biases uniform in ±1/√fan_in), drawn on the host so
    /// that every backend starts from the same numbers.
    pub fn new(sizes: &[usize], seeds: &[u64], device: &Device) -> Mlp {
        let m = seeds.len();
        let mut rngs: Vec<ChaCha8Rng> = seeds
            .iter()
            .map(|&s| ChaCha8Rng::seed_from_u64(s))
            .collect();
        let mut weights = Vec::new();
        let mut biases = Vec::new();
        for pair in sizes.windows(2) {
            let (fan_in, fan_out) = (pair[0], pair[1]);
            let bound = 1.0 / (fan_in as f32).sqrt();
            let mut w = Vec::with_capacity(m * fan_in * fan_out);
            let mut b = Vec::with_capacity(m * fan_out);
            for rng in rngs.iter_mut() {
                w.extend((0..fan_in * fan_out).map(|_| rng.random_range(-bound..bound)));
                b.extend((0..fan_out).map(|_| rng.random_range(-bound..bound)));
            }
            weights.push(Tensor::from_data(
                TensorData::new(w, [m, fan_in, fan_out]),
                device,
            ));
            biases.push(Tensor::from_data(
                TensorData::new(b, [m, 1, fan_out]),
                device,
            ));
        }
        Mlp { weights, biases }
    }

    /// `x: [M, B, in]` → `[M, B, out]`.
    pub fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        self.forward_normed(x, false)
    }

    /// [`Mlp::forward`], with `layer_norm` a LayerNorm (no gain or bias, ε = 1e-5) over each
    /// hidden layer's units before its ReLU.
    pub fn forward_normed(&self, x: Tensor<3>, layer_norm: bool) -> Tensor<3> {
        let last = self.weights.len() - 1;
        let mut h = x;
        for (l, (w, b)) in self.weights.iter().zip(&self.biases).enumerate() {
            h = h.matmul(w.clone()) + b.clone();
            if l < last {
                if layer_norm {
                    h = normalise(h);
                }
                h = relu(h);
            }
        }
        h
    }

    /// The same parameters as autodiff leaves that keep their gradients.
    pub fn tracked(&self) -> Mlp {
        let leaf = |t: &Tensor<3>| t.clone().autodiff().require_grad();
        Mlp {
            weights: self.weights.iter().map(leaf).collect(),
            biases: self.biases.iter().map(leaf).collect(),
        }
    }

    /// Every parameter tensor, weights then biases.
    pub fn params(&self) -> Vec<Tensor<3>> {
        self.weights.iter().chain(&self.biases).cloned().collect()
    }

    /// Every parameter tensor, weights then biases, moved out (held once, an optimiser
    /// step can then write them in place).
    pub fn into_params(self) -> Vec<Tensor<3>> {
        self.weights.into_iter().chain(self.biases).collect()
    }

    /// Rebuilds from [`Mlp::params`]' order.
    pub fn from_params(params: Vec<Tensor<3>>) -> Mlp {
        let layers = params.len() / 2;
        let mut it = params.into_iter();
        let weights = it.by_ref().take(layers).collect();
        let biases = it.collect();
        Mlp { weights, biases }
    }

    /// Polyak averaging `θ' ← τ θ + (1 − τ) θ'` with a per-member `tau: [M, 1, 1]`.
    pub fn polyak_toward(&mut self, online: &Mlp, tau: &Tensor<3>) {
        // θ' is moved out and back, so that each blend can write it in place; on the CPU
        // backend in one pass (the same expression).
        let blend = |t: Tensor<3>, o: &Tensor<3>| {
            if super::fused::on_flex(&t) {
                super::fused::polyak(t, o, tau)
            } else {
                polyak_ops(t, o, tau)
            }
        };
        self.weights = std::mem::take(&mut self.weights)
            .into_iter()
            .zip(&online.weights)
            .map(|(t, o)| blend(t, o))
            .collect();
        self.biases = std::mem::take(&mut self.biases)
            .into_iter()
            .zip(&online.biases)
            .map(|(t, o)| blend(t, o))
            .collect();
    }
}

/// One parameter's Polyak step `θ' + (θ − θ') τ` as burn ops (any backend).
pub fn polyak_ops(target: Tensor<3>, online: &Tensor<3>, tau: &Tensor<3>) -> Tensor<3> {
    let step = (online.clone() - target.clone()) * tau.clone();
    target + step
}

/// LayerNorm over the last axis without gain or bias: `(h − mean) / sqrt(var + 1e-5)`.
pub fn normalise(h: Tensor<3>) -> Tensor<3> {
    let mean = h.clone().mean_dim(2);
    let centred = h - mean;
    let var = centred.clone().square().mean_dim(2);
    centred / var.add_scalar(1e-5).sqrt()
}
