//! The batched SAC update: critic and actor parts, guided by demonstrations when asked.

use super::*;

impl Sac {
    /// [`Sac::update_in_parts`] with demonstrations shaping the step (see [`Guide`]).
    pub fn update_guided(
        &mut self,
        b: &Batch,
        noise: &Noise,
        guide: &Guide,
        parts: usize,
    ) -> Tensor<2> {
        assert!(
            (1..=MAX_PARTS).contains(&parts),
            "an update is cut into 1 to {MAX_PARTS} parts, not {parts}"
        );
        let samples = b.obs.dims()[1];
        assert!(guide.demos <= samples, "more D1 rows than samples");
        let ranges = part_ranges(samples, parts);
        let parts = shard(b, noise, parts);
        // Each part's D1 rows (a prefix of the part) and their floor.
        let demo_parts: Vec<(usize, Option<Tensor<3>>)> = ranges
            .iter()
            .map(|r| {
                let nd = guide.demos.clamp(r.start, r.end) - r.start;
                let floor = guide
                    .floor
                    .as_ref()
                    .filter(|_| nd > 0)
                    .map(|f| f.clone().narrow(1, r.start, nd));
                (nd, floor)
            })
            .collect();
        let parts: Vec<_> = parts.into_iter().zip(demo_parts).collect();
        let alpha = self.log_alpha.clone().exp(); // [K, 1, 1]

        // ---- critics ----
        let done = over(&parts, |((b, n), (nd, floor))| {
            self.critic_part(b, n, samples, *nd, floor.as_ref())
        });
        let ((q_loss, y_abs), g): ((Vec<_>, Vec<_>), Vec<_>) = done.into_iter().unzip();
        let q_loss = sum_parts(q_loss);
        // With behaviour cloning, the actor's Q term is divided by the minibatch's mean |y|
        // (at least 1), as TD3+BC does, so that bc_weight means the same at any reward scale
        // (α then weighs the entropy against that normalised Q).
        let q_scale = (guide.bc_weight > 0.0 && !guide.bc_only).then(|| {
            sum_parts(y_abs)
                .div_scalar(samples as f64)
                .clamp_min(1.0)
                .recip()
        });
        let critic = std::mem::take(&mut self.critic).into_params();
        self.critic = Mlp::from_params(adam_step(&mut self.critic_opt, critic, g));

        // ---- actor ----
        // The updated critics as constants: only π's parameters move here.
        let done = over(&parts, |((b, n), (nd, _))| {
            self.actor_part(b, n, (alpha.clone(), q_scale.as_ref()), samples, *nd, guide)
        });
        let ((pi_loss, logp_sum), g): ((Vec<_>, Vec<_>), Vec<_>) = done.into_iter().unzip();
        let pi_loss = sum_parts(pi_loss);
        let logp_mean = sum_parts(logp_sum).div_scalar(samples as f64);
        let actor = std::mem::take(&mut self.actor).into_params();
        self.actor = Mlp::from_params(adam_step(&mut self.actor_opt, actor, g));

        // ---- temperature ----
        // J_α = E[−log α (log π(a|s) + H̄)]: α grows while the entropy is below H̄. Linear in
        // log α, so its gradient is −(E[log π(a|s)] + H̄), with no graph to build.
        if !guide.freeze_alpha {
            let entropy_gap = logp_mean.clone() + self.target_entropy.clone();
            let g = vec![entropy_gap.neg()];
            self.log_alpha = self
                .alpha_opt
                .step(vec![self.log_alpha.clone()], g)
                .remove(0);
        }

        // ---- targets ----
        // Polyak averaging θ' ← τ θ + (1 − τ) θ'.
        self.critic_target.polyak_toward(&self.critic, &self.tau);
        self.updates += 1;

        let q_loss = q_loss.mul_scalar(0.5);
        let entropy = logp_mean.neg();
        Tensor::cat(vec![q_loss, pi_loss, alpha, entropy], 2).reshape([self.k, 4])
    }

    /// How many parts a minibatch of `samples` is cut into: two on the CPU backend (flex) once
    /// each part has at least [`MIN_PART`] samples, so that both cores of a small machine work
    /// on one update (its matmuls are too small for the BLAS's own threads to pay); one on a
    /// GPU, where one larger dispatch beats two. Fixed, not the machine's core count, so that
    /// a run gives the same numbers on any CPU.
    pub fn shards(&self, samples: usize) -> usize {
        if self.device == Device::flex() && samples >= MAX_PARTS * MIN_PART {
            MAX_PARTS
        } else {
            1
        }
    }

    /// One part's share of the critic loss `[K, 1, 1]` and its gradients.
    /// J_Q = E[(Q₁(s,a) − y)²] + E[(Q₂(s,a) − y)²] per member: the part's sums over its
    /// samples, divided by the whole minibatch's `samples`.
    /// The first `demos` rows of the part are D1 rows; with `floor`, their target is
    /// max(y, floor).
    fn critic_part(
        &self,
        b: &Batch,
        n: &Noise,
        samples: usize,
        demos: usize,
        floor: Option<&Tensor<3>>,
    ) -> ((Tensor<3>, Tensor<3>), Vec<Tensor<3>>) {
        let s = self.features(b.obs.clone());
        let mut y = self.bellman_target(b, n.next.clone());
        if let Some(f) = floor {
            y = floor_prefix(y, f, demos);
        }
        let y_abs = y.clone().abs().sum_dim(1);
        let critic = self.critic.tracked();
        let (q1, q2) = self.q(&critic, s, b.action.clone());
        let q_loss = ((q1 - y.clone()).square().sum_dim(1) + (q2 - y).square().sum_dim(1))
            .div_scalar(samples as f64);
        let grads = q_loss.clone().sum().backward();
        ((q_loss.inner(), y_abs), gradients(&critic.params(), &grads))
    }

    /// One part's share of the actor loss `[K, 1, 1]`, its Σ log π(a|s) `[K, 1, 1]` and the
    /// actor's gradients. J_π = E[α log π(a|s) − min(Q₁, Q₂)(s, a)], a = tanh(μ + σ ε)
    /// reparameterised, with the (updated) critics as constants.
    ///
    /// With a [`Guide`], the part's first `demos` rows (D1) add the behaviour-cloning term
    /// `bc_weight · Σ_demo w ‖tanh(μ(s)) − clip(a)‖² / guide.demos` (w the Q-filter's 0/1, or 1),
    /// and `bc_only` drops the SAC term (pre-training) and clones with the sampled action as
    /// well (the same term on tanh(μ + σε)), so that σ shrinks too. With BC on, the Q term is scaled by
    /// `q_scale` (1 / the minibatch's mean |y|).
    fn actor_part(
        &self,
        b: &Batch,
        n: &Noise,
        (alpha, q_scale): (Tensor<3>, Option<&Tensor<3>>),
        samples: usize,
        demos: usize,
        guide: &Guide,
    ) -> ((Tensor<3>, Tensor<3>), Vec<Tensor<3>>) {
        let s = self.features(b.obs.clone());
        let actor = self.actor.tracked();
        let (a, logp) = self.sample(&actor, s.clone(), n.current.clone());
        // Pre-training also clones with the sampled action, so that σ shrinks to the
        // demonstrations' spread instead of staying at its initial value.
        let sampled_bc = (guide.bc_only && demos > 0 && guide.bc_weight > 0.0).then(|| {
            (a.clone().narrow(1, 0, demos) - bc_targets(b, demos, guide))
                .square()
                .sum_dim(2)
                .sum_dim(1)
                .mul_scalar(guide.bc_weight / guide.demos as f64)
        });
        let mut pi_loss = if guide.bc_only {
            // No SAC term; log π times zero keeps every parameter in the graph (a part with
            // no D1 row then contributes zero gradients).
            logp.clone().sum_dim(1).mul_scalar(0.0)
        } else {
            let (q1, q2) = self.q(&self.critic, s.clone(), a);
            let q = match q_scale {
                Some(c) => q1.min_pair(q2) * c.clone(),
                None => q1.min_pair(q2),
            };
            (logp.clone() * alpha - q)
                .sum_dim(1)
                .div_scalar(samples as f64)
        };
        if demos > 0 && guide.bc_weight > 0.0 {
            let bc = self.bc_term(&actor, b, s, demos, guide);
            pi_loss = pi_loss + bc;
        }
        if let Some(bc) = sampled_bc {
            pi_loss = pi_loss + bc;
        }
        let logp_sum = logp.inner().sum_dim(1);
        let grads = pi_loss.clone().sum().backward();
        let g = gradients(&actor.params(), &grads);
        ((pi_loss.inner(), logp_sum), g)
    }
}
