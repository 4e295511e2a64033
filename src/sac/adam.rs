//! Adam (Kingma & Ba 2015) over batched parameters, with a learning rate per member
//! (`lr: [M, 1, 1]`), so that members of a batched learner can differ in their rates.
//! β₁ = 0.9, β₂ = 0.999, ε = 1e-8, bias-corrected, as PyTorch's `torch.optim.Adam`.
//!
//! One difference: a moment that falls below the smallest normal float32 (2⁻¹²⁶ ≈ 1.2e-38)
//! is set to 0. A weight whose gradient is exactly 0 (a ReLU unit dead on the whole
//! minibatch) has its m shrink by β₁ a step, into the subnormal range after about 750
//! steps (from 1e-4), and then stay there for about 150 more; every operation on a subnormal takes a
//! microcode assist on x86, and a trained learner has many such moments (the rates with and
//! without the flush: `docs/performance.md`).
//! The parameters move the same either way (such an m moves its weight by less than
//! lr · 2⁻¹²⁶ / ε ≈ 1e-30 · lr; the main job's metrics are the same bits).

use burn::tensor::Tensor;

/// β₁.
pub const BETA1: f32 = 0.9;
/// β₂.
pub const BETA2: f32 = 0.999;
/// ε.
pub const EPS: f32 = 1e-8;

/// Moment estimates of a list of parameters.
#[derive(Clone, Debug)]
pub struct Adam {
    /// First moments, one per parameter.
    pub m: Vec<Tensor<3>>,
    /// Second moments.
    pub v: Vec<Tensor<3>>,
    /// Steps taken.
    pub t: u64,
    /// Learning rate per member, `[M, 1, 1]` (0 freezes a member).
    pub lr: Tensor<3>,
}

impl Adam {
    /// Zero moments for `params`.
    pub fn new(params: &[Tensor<3>], lr: Tensor<3>) -> Adam {
        Adam {
            m: params.iter().map(|p| p.zeros_like()).collect(),
            v: params.iter().map(|p| p.zeros_like()).collect(),
            t: 0,
            lr,
        }
    }

    /// One step: returns the updated parameters (`grads[i]` is the gradient of `params[i]`).
    pub fn step(&mut self, params: Vec<Tensor<3>>, grads: Vec<Tensor<3>>) -> Vec<Tensor<3>> {
        self.begin_step();
        let moved: Vec<_> = params
            .into_iter()
            .zip(grads)
            .zip(self.take_moments())
            .map(|((p, g), (m, v))| self.moved(p, vec![g], m, v))
            .collect();
        self.finish_step(moved)
    }

    /// Starts a step: counts it (the bias corrections of [`Adam::moved`] use the count).
    pub fn begin_step(&mut self) {
        self.t += 1;
    }

    /// The moments `(m, v)` of every parameter, moved out for [`Adam::moved`] (until
    /// [`Adam::finish_step`] puts the new ones back): a tensor held once is updated in place.
    pub fn take_moments(&mut self) -> Vec<(Tensor<3>, Tensor<3>)> {
        std::mem::take(&mut self.m)
            .into_iter()
            .zip(std::mem::take(&mut self.v))
            .collect()
    }

    /// A parameter `p` with moments `(m, v)` (from [`Adam::take_moments`]) moved by the sum
    /// of its gradients `grads` (a minibatch's parts, summed in order) in the step begun: the
    /// new parameter and its new moments `(θ, m, v)`. Pure, so parameters can move in
    /// parallel. Every argument is consumed, so that the step can write them in place: on the
    /// CPU backend in one pass ([`super::fused::adam`]), elsewhere as [`Adam::moved_ops`].
    pub fn moved(
        &self,
        p: Tensor<3>,
        grads: Vec<Tensor<3>>,
        m: Tensor<3>,
        v: Tensor<3>,
    ) -> (Tensor<3>, Tensor<3>, Tensor<3>) {
        if super::fused::on_flex(&p) {
            super::fused::adam(p, grads, (m, v), self.lr.clone(), self.bias_corrections())
        } else {
            self.moved_ops(p, grads, m, v)
        }
    }

    /// [`Adam::moved`] as burn ops (any backend): the same float32 expressions.
    pub fn moved_ops(
        &self,
        p: Tensor<3>,
        grads: Vec<Tensor<3>>,
        m: Tensor<3>,
        v: Tensor<3>,
    ) -> (Tensor<3>, Tensor<3>, Tensor<3>) {
        let (bc1, bc2) = self.bias_corrections();
        let g = grads
            .into_iter()
            .reduce(|a, b| a + b)
            .expect("a parameter has at least one gradient");
        // m ← β₁ m + (1 − β₁) g;  v ← β₂ v + (1 − β₂) g², each 0 where subnormal.
        let m = flushed(m.mul_scalar(BETA1) + g.clone().mul_scalar(1.0 - BETA1));
        let v = flushed(v.mul_scalar(BETA2) + (g.clone() * g).mul_scalar(1.0 - BETA2));
        // θ ← θ − lr · m̂ / (√v̂ + ε), with m̂ = m / (1 − β₁ᵗ), v̂ = v / (1 − β₂ᵗ).
        let denom = v.clone().div_scalar(bc2).sqrt().add_scalar(EPS);
        let p = p - m.clone().div_scalar(bc1).div(denom) * self.lr.clone();
        (p, m, v)
    }

    /// The bias corrections `(1 − β₁ᵗ, 1 − β₂ᵗ)` of the step begun.
    fn bias_corrections(&self) -> (f32, f32) {
        (
            1.0 - BETA1.powi(self.t as i32),
            1.0 - BETA2.powi(self.t as i32),
        )
    }

    /// Ends a step: keeps the new moments of [`Adam::moved`] (in parameter order) and returns
    /// the new parameters.
    pub fn finish_step(&mut self, moved: Vec<(Tensor<3>, Tensor<3>, Tensor<3>)>) -> Vec<Tensor<3>> {
        let mut out = Vec::with_capacity(moved.len());
        self.m.clear();
        self.v.clear();
        for (p, m, v) in moved {
            self.m.push(m);
            self.v.push(v);
            out.push(p);
        }
        out
    }
}

/// `t` with its subnormal elements set to 0 (see the module's note).
pub fn flushed(t: Tensor<3>) -> Tensor<3> {
    let tiny = t.clone().abs().lower_elem(f32::MIN_POSITIVE);
    t.mask_fill(tiny, 0.0)
}
