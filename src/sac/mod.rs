//! Soft actor-critic (Haarnoja et al. 2018/2019; SPEC §6) for K independent members at once.
//!
//! Every network holds its members' weights as `[K, in, out]` tensors, so one update of K
//! learners is the same handful of batched matmuls as one update of one learner: K = 1 is the
//! ordinary learner, there is no second code path. The twin critics are one batch of 2K
//! perceptrons (critic c of member m is row `c·K + m`). Members never mix: every loss is a sum
//! of per-member means, so each member's gradients are those of its own loss.
//!
//! Tensors are `[K, B, ·]`: member, sample, feature. The learner sees tensors, never wgpu.

pub mod adam;
mod bench;
pub mod config;
pub mod draw;
pub mod fused;
mod guide;
mod members;
pub mod net;
mod parts;
pub mod replay;
mod update;

pub use bench::bench_learner;
pub use guide::Guide;
use guide::{bc_targets, floor_prefix};
use parts::{adam_step, over, part_ranges, shard, sum_parts};
pub use parts::{MAX_PARTS, MIN_PART};

use crate::model::{JOINTS, MARGIN_GRADIENT, OBS, WIRE_VECTORS};
use adam::Adam;
use burn::tensor::activation::{softplus, tanh};
use burn::tensor::{Device, Tensor, TensorData};
use net::Mlp;

/// Action dimension |A|.
pub const ACT: usize = JOINTS;

/// What all members share: the architecture and the minibatch.
#[derive(Debug, Clone, PartialEq)]
pub struct SacShape {
    /// Values per observation (`env.observation`'s width: 30, 48 extended, 54 gradient).
    pub obs_width: usize,
    /// Hidden widths of actor and critics.
    pub hidden: Vec<usize>,
    /// Minibatch size.
    pub batch_size: usize,
    /// Bounds of the actor's log-std.
    pub log_std_min: f64,
    /// Upper bound of the log-std.
    pub log_std_max: f64,
    /// The networks see `obs · input_map` (`[w, w]`, row-major, w = `obs_width`): a fixed invertible linear
    /// map of the observation (same information, better conditioned features).
    pub input_map: Vec<f32>,
    /// LayerNorm (no gain or bias) after every hidden layer of the critics, before the ReLU.
    pub critic_layer_norm: bool,
    /// When set, `(threshold, cap)` in cm: the 12 distance features (d, d_l) become each
    /// link's clearance above the collision threshold, clipped to `[0, cap]` and divided by
    /// `cap`, instead of their linear map.
    pub clearance: Option<(f32, f32)>,
    /// When set, R in cm: the extended observation's 18 wire-vector features become each
    /// link's direction times clip(1 − |v|/R, 0, 1) (`sac.wire_feature_range`), and the
    /// gradient observation's 6 margin-gradient features its direction times clip(1 − m/R,
    /// 0, 1), m the smallest |v|.
    pub wire_range: Option<f32>,
}

/// One member's hyperparameters.
#[derive(Debug, Clone, PartialEq)]
pub struct Member {
    /// Seed of its initial weights.
    pub seed: u64,
    /// Discount γ.
    pub gamma: f64,
    /// Polyak coefficient τ.
    pub tau: f64,
    /// Actor learning rate.
    pub actor_lr: f64,
    /// Critic learning rate.
    pub critic_lr: f64,
    /// Temperature learning rate.
    pub alpha_lr: f64,
    /// Initial α.
    pub initial_alpha: f64,
    /// Target entropy H̄.
    pub target_entropy: f64,
}

/// A minibatch of transitions, `[K, B, ·]`.
#[derive(Debug, Clone)]
pub struct Batch {
    /// s.
    pub obs: Tensor<3>,
    /// a.
    pub action: Tensor<3>,
    /// r, `[K, B, 1]`.
    pub reward: Tensor<3>,
    /// s'.
    pub next_obs: Tensor<3>,
    /// 1 where s' is terminal (success, collision, out of range), 0 otherwise: a time-out is
    /// not terminal and bootstraps. `[K, B, 1]`.
    pub terminated: Tensor<3>,
}

impl Batch {
    /// The same function applied to every column.
    pub fn map(&self, f: impl Fn(&Tensor<3>) -> Tensor<3>) -> Batch {
        Batch {
            obs: f(&self.obs),
            action: f(&self.action),
            reward: f(&self.reward),
            next_obs: f(&self.next_obs),
            terminated: f(&self.terminated),
        }
    }
}

/// The standard-normal draws of one update, `[K, B, |A|]`: for a' ~ π(·|s') and a ~ π(·|s).
#[derive(Debug, Clone)]
pub struct Noise {
    /// For the target's next action.
    pub next: Tensor<3>,
    /// For the actor's reparameterised action.
    pub current: Tensor<3>,
}

impl Noise {
    /// Fresh standard-normal draws for K members and B samples, from the device's generator.
    pub fn standard(k: usize, b: usize, device: &Device) -> Noise {
        let draw = || {
            draw::random(
                [k, b, ACT],
                burn::tensor::Distribution::Normal(0.0, 1.0),
                device,
            )
        };
        Noise {
            next: draw(),
            current: draw(),
        }
    }
}

/// Columns of [`Sac::update`]'s statistics.
pub const STAT_NAMES: [&str; 4] = ["q_loss", "pi_loss", "alpha", "entropy"];

/// K soft actor-critic learners.
#[derive(Debug, Clone)]
pub struct Sac {
    /// Members.
    pub k: usize,
    /// Shared shape.
    pub shape: SacShape,
    /// Members' hyperparameters.
    pub members: Vec<Member>,
    /// Policy π: obs → (mean, pre-log-std), K members.
    pub actor: Mlp,
    /// Twin critics Q₁, Q₂: (obs, action) → value, 2K members.
    pub critic: Mlp,
    /// Polyak-averaged copies of the critics.
    pub critic_target: Mlp,
    /// log α, `[K, 1, 1]`.
    pub log_alpha: Tensor<3>,
    /// Optimiser of the actor.
    pub actor_opt: Adam,
    /// Optimiser of the critics.
    pub critic_opt: Adam,
    /// Optimiser of log α.
    pub alpha_opt: Adam,
    /// Gradient steps taken.
    pub updates: u64,
    gamma: Tensor<3>,
    tau: Tensor<3>,
    target_entropy: Tensor<3>,
    input_map: Tensor<3>,
    device: Device,
}

/// `[M, 1, 1]` from per-member values.
fn per_member(values: impl Iterator<Item = f64>, device: &Device) -> Tensor<3> {
    let v: Vec<f32> = values.map(|x| x as f32).collect();
    let m = v.len();
    Tensor::from_data(TensorData::new(v, [m, 1, 1]), device)
}

impl Sac {
    /// Fresh learners on `device` (a plain device: autodiff is switched on inside the update).
    pub fn new(shape: SacShape, members: Vec<Member>, device: &Device) -> Sac {
        let k = members.len();
        assert!(k > 0, "a learner needs at least one member");
        let sizes = |input: usize, output: usize| {
            let mut s = vec![input];
            s.extend(&shape.hidden);
            s.push(output);
            s
        };
        // Independent streams per member and network, derived from the member's seed.
        let seeds = |salt: u64| -> Vec<u64> {
            members
                .iter()
                .map(|m| m.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ salt)
                .collect()
        };
        let w = shape.obs_width;
        let actor = Mlp::new(&sizes(w, 2 * ACT), &seeds(1), device);
        let mut critic_seeds = seeds(2);
        critic_seeds.extend(seeds(3));
        let critic = Mlp::new(&sizes(w + ACT, 1), &critic_seeds, device);
        let critic_target = critic.clone();
        let log_alpha = per_member(members.iter().map(|m| m.initial_alpha.ln()), device);
        let twice =
            |f: fn(&Member) -> f64| per_member(members.iter().chain(&members).map(f), device);
        let actor_opt = Adam::new(
            &actor.params(),
            per_member(members.iter().map(|m| m.actor_lr), device),
        );
        let critic_opt = Adam::new(&critic.params(), twice(|m| m.critic_lr));
        let alpha_opt = Adam::new(
            std::slice::from_ref(&log_alpha),
            per_member(members.iter().map(|m| m.alpha_lr), device),
        );
        assert_eq!(shape.input_map.len(), w * w, "input_map is [{w}, {w}]");
        let input_map =
            Tensor::from_data(TensorData::new(shape.input_map.clone(), [1, w, w]), device);
        Sac {
            k,
            gamma: per_member(members.iter().map(|m| m.gamma), device),
            tau: twice(|m| m.tau),
            target_entropy: per_member(members.iter().map(|m| m.target_entropy), device),
            input_map,
            shape,
            members,
            actor,
            critic,
            critic_target,
            log_alpha,
            actor_opt,
            critic_opt,
            alpha_opt,
            updates: 0,
            device: device.clone(),
        }
    }

    /// The device the learners live on.
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// The networks' input features of observations `[K, B, w]`: the observation through
    /// the fixed input map (and the clearance feature, when on; see [`SacShape`]).
    pub fn features(&self, obs: Tensor<3>) -> Tensor<3> {
        let linear = obs
            .clone()
            .matmul(self.input_map.clone().repeat_dim(0, self.k));
        let linear = match self.shape.wire_range {
            Some(range) if self.shape.obs_width > OBS => {
                let [k, b, w] = obs.dims();
                let v = obs
                    .clone()
                    .narrow(2, OBS, WIRE_VECTORS)
                    .reshape([k, b, JOINTS, 3]);
                let len = v.clone().powf_scalar(2.0).sum_dim(3).sqrt();
                // 1 at contact, 0 from `range` on.
                let nearness = |m: Tensor<4>| {
                    m.div_scalar(range as f64)
                        .neg()
                        .add_scalar(1.0)
                        .clamp(0.0, 1.0)
                };
                // Direction times nearness (0 where the vector is 0).
                let dir = v / len.clone().add_scalar(1e-6);
                let wire = (dir * nearness(len.clone())).reshape([k, b, WIRE_VECTORS]);
                let mut parts = vec![linear.narrow(2, 0, OBS), wire];
                if w > OBS + WIRE_VECTORS {
                    // The margin gradient's direction times the nearness of the smallest margin.
                    let g = obs
                        .clone()
                        .narrow(2, OBS + WIRE_VECTORS, MARGIN_GRADIENT)
                        .reshape([k, b, 1, MARGIN_GRADIENT]);
                    let g_len = g.clone().powf_scalar(2.0).sum_dim(3).sqrt();
                    let near = nearness(len.min_dim(2));
                    let g = g / g_len.add_scalar(1e-6) * near;
                    parts.push(g.reshape([k, b, MARGIN_GRADIENT]));
                }
                Tensor::cat(parts, 2)
            }
            _ => linear,
        };
        match self.shape.clearance {
            None => linear,
            Some((threshold, cap)) => {
                let d = 3 * JOINTS;
                let clearance = obs
                    .narrow(2, d, 2 * JOINTS)
                    .sub_scalar(threshold as f64)
                    .clamp(0.0, cap as f64)
                    .div_scalar(cap as f64);
                let w = self.shape.obs_width;
                let mut parts = vec![linear.clone().narrow(2, 0, d), clearance];
                if w > OBS {
                    parts.push(linear.narrow(2, OBS, w - OBS));
                }
                Tensor::cat(parts, 2)
            }
        }
    }

    /// Mean and log-std of π(·|s), each `[K, B, |A|]`; the log-std squashed smoothly into
    /// `[log_std_min, log_std_max]`.
    fn policy(&self, actor: &Mlp, features: Tensor<3>) -> (Tensor<3>, Tensor<3>) {
        let out = actor.forward(features);
        let [k, b, _] = out.dims();
        let mean = out.clone().slice([0..k, 0..b, 0..ACT]);
        let raw = out.slice([0..k, 0..b, ACT..2 * ACT]);
        let (lo, hi) = (self.shape.log_std_min, self.shape.log_std_max);
        let log_std = tanh(raw)
            .add_scalar(1.0)
            .mul_scalar(0.5 * (hi - lo))
            .add_scalar(lo);
        (mean, log_std)
    }

    /// a = tanh(μ + σ ε) and log π(a|s), `[K, B, |A|]` and `[K, B, 1]`.
    fn sample(&self, actor: &Mlp, features: Tensor<3>, noise: Tensor<3>) -> (Tensor<3>, Tensor<3>) {
        let (mean, log_std) = self.policy(actor, features);
        let u = mean + log_std.clone().exp() * noise.clone();
        tanh_gaussian(u, log_std, noise)
    }

    /// Q₁(s, a), Q₂(s, a), each `[K, B, 1]`.
    fn q(&self, critic: &Mlp, features: Tensor<3>, action: Tensor<3>) -> (Tensor<3>, Tensor<3>) {
        let k = self.k;
        let x = Tensor::cat(vec![features, action], 2).repeat_dim(0, 2);
        let out = critic.forward_normed(x, self.shape.critic_layer_norm);
        let [_, b, _] = out.dims();
        (
            out.clone().slice([0..k, 0..b, 0..1]),
            out.slice([k..2 * k, 0..b, 0..1]),
        )
    }

    /// Actions for observations `[K, N, 30]`: a sample of π (`noise` given) or its mean
    /// action tanh(μ) (`noise = None`, for evaluation).
    pub fn act(&self, obs: Tensor<3>, noise: Option<Tensor<3>>) -> Tensor<3> {
        let f = self.features(obs);
        match noise {
            Some(n) => self.sample(&self.actor, f, n).0,
            None => tanh(self.policy(&self.actor, f).0),
        }
    }

    /// One gradient step of every member on its minibatch. Returns the statistics
    /// `[K, 4]` (columns [`STAT_NAMES`]) on the device: nothing is read back here.
    ///
    /// On the CPU the minibatch is cut into [`Sac::shards`] parts along the sample axis, and
    /// each part's forward and backward passes run on their own thread (rayon), each with its
    /// own autodiff graph: every loss is a sum over samples, so the gradient of the whole
    /// minibatch is the sum of the parts' gradients. The optimiser steps once on that sum.
    pub fn update(&mut self, b: &Batch, noise: &Noise) -> Tensor<2> {
        self.update_in_parts(b, noise, self.shards(b.obs.dims()[1]))
    }

    /// [`Sac::update`] with the minibatch cut into `parts` (1 or [`MAX_PARTS`]) ranges of
    /// samples: the same step up to float rounding, whatever `parts` is.
    pub fn update_in_parts(&mut self, b: &Batch, noise: &Noise, parts: usize) -> Tensor<2> {
        self.update_guided(b, noise, &Guide::none(), parts)
    }
}

impl Sac {
    /// One gradient step of every member on a uniform minibatch of `replay` (its own region),
    /// with fresh noise from the device's generator: the training loop's and P-SAC
    /// pre-training's step. Returns [`Sac::update`]'s statistics.
    pub fn learn_from(&mut self, replay: &replay::Replay) -> Tensor<2> {
        let b = self.shape.batch_size;
        let batch = replay.sample(b);
        let noise = Noise::standard(self.k, b, &self.device);
        self.update(&batch, &noise)
    }

    /// [`Sac::learn_from`] with D1 rows at the front of every minibatch (`guide.demos` of
    /// them, from the replay's protected rows) shaping the step; `mc_floor` raises their
    /// critic targets to their return-to-go (when the replay knows it).
    pub fn learn_guided(
        &mut self,
        replay: &replay::Replay,
        guide: Guide,
        mc_floor: bool,
    ) -> Tensor<2> {
        if guide.is_plain() {
            return self.learn_from(replay);
        }
        let b = self.shape.batch_size;
        let (batch, floor) = replay.sample_with_demos(b, guide.demos);
        let noise = Noise::standard(self.k, b, &self.device);
        let guide = Guide {
            floor: if mc_floor { floor } else { None },
            ..guide
        };
        let parts = self.shards(b);
        self.update_guided(&batch, &noise, &guide, parts)
    }

    /// Forgets the actor optimiser's moments (P-SAC's hand-over from behaviour cloning: its
    /// second moments, shrunk by a fitted BC loss, would blow up the first online steps).
    pub fn reset_actor_optimiser(&mut self) {
        let lr = self.actor_opt.lr.clone();
        self.actor_opt = Adam::new(&self.actor.params(), lr);
    }

    /// Sets every member's temperature α (P-SAC's hand-over value).
    pub fn set_alpha(&mut self, alpha: f64) {
        self.log_alpha = self
            .log_alpha
            .clone()
            .mul_scalar(0.0)
            .add_scalar(alpha.ln());
    }

    /// The soft Bellman target of the critics, `[K, B, 1]` (plain tensors: a constant for the
    /// critic step); `noise_next` draws a' ~ π(·|s').
    pub fn bellman_target(&self, b: &Batch, noise_next: Tensor<3>) -> Tensor<3> {
        let s_next = self.features(b.next_obs.clone());
        let alpha = self.log_alpha.clone().exp();
        // a' ~ π(·|s') and its log-probability.
        let (a_next, logp_next) = self.sample(&self.actor, s_next.clone(), noise_next);
        let (tq1, tq2) = self.q(&self.critic_target, s_next, a_next);
        // Soft value of s': the smaller target critic minus α log π(a'|s').
        let v_next = tq1.min_pair(tq2) - logp_next * alpha;
        // y = r + γ (1 − terminated) V(s'): a time-out is not terminal and bootstraps.
        let not_done = b.terminated.clone().neg().add_scalar(1.0);
        b.reward.clone() + not_done * v_next * self.gamma.clone()
    }

    /// The critic loss of [`Sac::update`] (mean of the two critics' MSE against the soft
    /// Bellman target), `[K, 1, 1]`, without a step: for diagnostics.
    pub fn critic_loss(&self, b: &Batch, noise_next: Tensor<3>) -> Tensor<3> {
        let s = self.features(b.obs.clone());
        let y = self.bellman_target(b, noise_next);
        let (q1, q2) = self.q(&self.critic, s, b.action.clone());
        ((q1 - y.clone()).square().mean_dim(1) + (q2 - y).square().mean_dim(1)).mul_scalar(0.5)
    }
}

/// The gradients of `params` (all of which took part in the loss).
fn gradients(params: &[Tensor<3>], grads: &burn::tensor::Gradients) -> Vec<Tensor<3>> {
    params
        .iter()
        .map(|p| {
            p.grad(grads)
                .expect("every parameter takes part in its loss")
        })
        .collect()
}

/// a = tanh(u) with u = μ + σ ε, and log π(a) = Σ_j [log N(ε_j) − log σ_j − log(1 − tanh²u_j)],
/// the last term in the stable form log(1 − tanh²u) = 2 (log 2 − u − softplus(−2u)).
pub fn tanh_gaussian(u: Tensor<3>, log_std: Tensor<3>, noise: Tensor<3>) -> (Tensor<3>, Tensor<3>) {
    let half_log_2pi = 0.5 * (2.0 * std::f64::consts::PI).ln();
    let gauss = noise.square().mul_scalar(-0.5) - log_std.add_scalar(half_log_2pi);
    let log_det = (u.clone().neg().add_scalar(std::f64::consts::LN_2)
        - softplus(u.clone().mul_scalar(-2.0), 1.0))
    .mul_scalar(2.0);
    let logp = (gauss - log_det).sum_dim(2);
    (tanh(u), logp)
}
