//! The members of a K-batched learner: stopping some, and one member alone as a learner.

use super::adam::Adam;
use super::net::Mlp;
use super::{per_member, Sac};
use burn::tensor::Tensor;

/// Rows `rows` (dim 0) of `t`, in that order.
pub(super) fn pick(t: &Tensor<3>, rows: &[usize]) -> Tensor<3> {
    Tensor::cat(rows.iter().map(|&r| t.clone().narrow(0, r, 1)).collect(), 0)
}

impl Sac {
    /// Stops the members whose `alive` entry is false: their learning rates become 0, so their
    /// parameters no longer move (the others are untouched: members never mix).
    pub fn stop_members(&mut self, alive: &[bool]) {
        assert_eq!(alive.len(), self.k, "one flag per member");
        let mask = |twice: bool| {
            let v = alive.iter().chain(if twice { alive } else { &[] });
            per_member(v.map(|&a| if a { 1.0 } else { 0.0 }), &self.device)
        };
        self.actor_opt.lr = self.actor_opt.lr.clone() * mask(false);
        self.critic_opt.lr = self.critic_opt.lr.clone() * mask(true);
        self.alpha_opt.lr = self.alpha_opt.lr.clone() * mask(false);
    }

    /// Member `m` alone, as a K = 1 learner (weights, optimiser state and hyperparameters):
    /// what a sweep saves as one trial's checkpoint.
    pub fn select(&self, m: usize) -> Sac {
        assert!(m < self.k, "member {m} of {}", self.k);
        let one = [m];
        let two = [m, self.k + m];
        let net = |n: &Mlp, rows: &[usize]| {
            Mlp::from_params(n.params().iter().map(|t| pick(t, rows)).collect())
        };
        let opt = |o: &Adam, rows: &[usize]| Adam {
            m: o.m.iter().map(|t| pick(t, rows)).collect(),
            v: o.v.iter().map(|t| pick(t, rows)).collect(),
            t: o.t,
            lr: pick(&o.lr, rows),
        };
        Sac {
            k: 1,
            shape: self.shape.clone(),
            members: vec![self.members[m].clone()],
            actor: net(&self.actor, &one),
            critic: net(&self.critic, &two),
            critic_target: net(&self.critic_target, &two),
            log_alpha: pick(&self.log_alpha, &one),
            actor_opt: opt(&self.actor_opt, &one),
            critic_opt: opt(&self.critic_opt, &two),
            alpha_opt: opt(&self.alpha_opt, &one),
            updates: self.updates,
            gamma: pick(&self.gamma, &one),
            tau: pick(&self.tau, &two),
            target_entropy: pick(&self.target_entropy, &one),
            input_map: self.input_map.clone(),
            device: self.device.clone(),
        }
    }
}
