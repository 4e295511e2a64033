//! How demonstrations shape an update: P-SAC's [`Guide`] (the D1 rows of every minibatch),
//! the behaviour-cloning term with its Q-filter, and the Monte-Carlo floor of the target.

use super::net::Mlp;
use super::{gradients, Batch, Sac, ACT};
use burn::tensor::activation::tanh;
use burn::tensor::Tensor;

/// How demonstrations shape one update (P-SAC's D1 rows, the first `demos` rows of every
/// member's minibatch); [`Guide::none`] is plain SAC, exactly.
#[derive(Debug, Clone)]
pub struct Guide {
    /// D1 rows at the front of each member's minibatch.
    pub demos: usize,
    /// The D1 rows' Monte-Carlo return-to-go `[K, demos, 1]`: the critic target of a D1 row is
    /// max(y, return-to-go) (Cal-QL's floor), when given.
    pub floor: Option<Tensor<3>>,
    /// Weight of the behaviour-cloning term on the D1 rows: the mean over them of
    /// ‖tanh(μ(s)) − clip(a_demo)‖² (0 = off).
    pub bc_weight: f64,
    /// Clone a D1 row only where min Q(s, a_demo) ≥ min Q(s, tanh(μ(s))) (Nair et al. 2018).
    pub q_filter: bool,
    /// BC targets are clipped to ±this (inside the tanh range).
    pub bc_clip: f64,
    /// The actor learns by behaviour cloning alone (pre-training): no SAC actor term.
    pub bc_only: bool,
    /// Hold α (no temperature step).
    pub freeze_alpha: bool,
}

impl Guide {
    /// Plain SAC.
    pub fn none() -> Guide {
        Guide {
            demos: 0,
            floor: None,
            bc_weight: 0.0,
            q_filter: false,
            bc_clip: 1.0,
            bc_only: false,
            freeze_alpha: false,
        }
    }

    /// Whether it changes anything.
    pub fn is_plain(&self) -> bool {
        self.demos == 0 && !self.bc_only && !self.freeze_alpha
    }
}

/// The behaviour-cloning targets: the demonstrated actions of a part's first `demos` rows,
/// clipped inside the tanh range (`Guide::bc_clip`).
pub(super) fn bc_targets(b: &Batch, demos: usize, guide: &Guide) -> Tensor<3> {
    b.action
        .clone()
        .narrow(1, 0, demos)
        .clamp(-guide.bc_clip, guide.bc_clip)
}

impl Sac {
    /// The behaviour-cloning term of a part's first `demos` rows, `[K, 1, 1]` (on `actor`'s
    /// graph).
    pub(super) fn bc_term(
        &self,
        actor: &Mlp,
        b: &Batch,
        s: Tensor<3>,
        demos: usize,
        guide: &Guide,
    ) -> Tensor<3> {
        let s_d = s.narrow(1, 0, demos);
        let a_d = bc_targets(b, demos, guide);
        let mu = tanh(self.policy(actor, s_d.clone()).0);
        let err = (mu.clone() - a_d.clone()).square().sum_dim(2); // [K, d, 1]
        let keep = if guide.q_filter {
            self.q_filter(s_d, a_d, mu.inner())
        } else {
            Tensor::ones(err.dims(), &self.device)
        };
        (err * keep)
            .sum_dim(1)
            .mul_scalar(guide.bc_weight / guide.demos as f64)
    }

    /// The Q-filter's 0/1 per row `[K, d, 1]`: 1 where min Q(s, a_demo) ≥ min Q(s, a_pi) under
    /// the current critics (constants).
    pub fn q_filter(&self, features: Tensor<3>, a_demo: Tensor<3>, a_pi: Tensor<3>) -> Tensor<3> {
        let (d1, d2) = self.q(&self.critic, features.clone(), a_demo);
        let (p1, p2) = self.q(&self.critic, features, a_pi);
        d1.min_pair(d2).greater_equal(p1.min_pair(p2)).float()
    }

    /// The behaviour-cloning loss of [`Guide`] on a whole batch of D1 rows (all rows demo
    /// rows), `[K, 1, 1]`, with its gradient for the actor's parameters: for tests and
    /// diagnostics.
    pub fn bc_loss(&self, b: &Batch, guide: &Guide) -> (Tensor<3>, Vec<Tensor<3>>) {
        let n = b.obs.dims()[1];
        let guide = Guide {
            demos: n,
            ..guide.clone()
        };
        let actor = self.actor.tracked();
        let s = self.features(b.obs.clone());
        // log π · 0 keeps the log-std half of the last layer in the graph.
        let (_, logp) = self.sample(
            &actor,
            s.clone(),
            Tensor::zeros([self.k, n, ACT], &self.device),
        );
        let bc = self.bc_term(&actor, b, s, n, &guide);
        let loss = bc + logp.sum_dim(1).mul_scalar(0.0);
        let grads = loss.clone().sum().backward();
        (loss.inner(), gradients(&actor.params(), &grads))
    }

    /// The critics' target of [`Sac::update`] with the MC floor on the first `demos` rows:
    /// max(y, floor) there, y elsewhere, `[K, B, 1]`.
    pub fn floored_target(&self, b: &Batch, noise_next: Tensor<3>, floor: &Tensor<3>) -> Tensor<3> {
        let demos = floor.dims()[1];
        floor_prefix(self.bellman_target(b, noise_next), floor, demos)
    }
}

/// `y` with its first `demos` rows raised to at least `floor` `[K, demos, 1]`.
pub(super) fn floor_prefix(y: Tensor<3>, floor: &Tensor<3>, demos: usize) -> Tensor<3> {
    let b = y.dims()[1];
    let head = y.clone().narrow(1, 0, demos).max_pair(floor.clone());
    if demos == b {
        head
    } else {
        Tensor::cat(vec![head, y.narrow(1, demos, b - demos)], 1)
    }
}
