//! The learner's and the run's sections (`[sac]`, `[train]`, `[psac]`, `[run]`) and their
//! defaults (the paper's Table 4 and the run's).

use crate::model::JOINTS;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// `[sac]`: soft actor-critic (SPEC §6, the paper's Table 4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SacConfig {
    /// Discount γ.
    pub gamma: f64,
    /// Polyak coefficient τ of the target critics.
    pub tau: f64,
    /// Minibatch size.
    pub batch_size: usize,
    /// Hidden layer widths of actor and critics.
    pub hidden: Vec<usize>,
    /// Actor learning rate (Adam).
    pub actor_lr: f64,
    /// Critic learning rate (Adam).
    pub critic_lr: f64,
    /// Temperature learning rate (Adam on log α).
    pub alpha_lr: f64,
    /// Initial temperature α.
    pub initial_alpha: f64,
    /// Target entropy (−|A| = −6 by default).
    pub target_entropy: f64,
    /// Replay buffer capacity (transitions per learner).
    pub buffer_size: usize,
    /// Lower bound of the actor's log-std (the raw output is squashed into the bounds).
    pub log_std_min: f64,
    /// Upper bound of the actor's log-std.
    pub log_std_max: f64,
    /// The networks see the observed distances (cm) multiplied by this (angles as they are).
    pub distance_scale: f64,
    /// LayerNorm after every hidden layer of the critics.
    pub critic_layer_norm: bool,
    /// The networks see each link's clearance above the collision threshold (with
    /// scenario.wire_radius), clipped to 0..5 cm, instead of the scaled distances.
    pub clearance_feature: bool,
    /// With `env.observation = "extended"` or `"gradient"` and R > 0 (cm): the networks see
    /// each link's wire vector v (as long as the link's margin) as its direction times
    /// clip(1 − |v|/R, 0, 1), 1 at contact and 0 from R on, instead of v times
    /// `distance_scale` (which is ~0 near a wire, where it matters), and the margin gradient g
    /// likewise as g/|g| times clip(1 − m/R, 0, 1), m the smallest |v|; 0 = off.
    pub wire_feature_range: f64,
}

impl Default for SacConfig {
    fn default() -> Self {
        SacConfig {
            gamma: 0.99,
            tau: 0.01,
            batch_size: 256,
            hidden: vec![128, 256, 128],
            actor_lr: 1e-3,
            critic_lr: 1e-3,
            alpha_lr: 1e-3,
            initial_alpha: 1.0,
            target_entropy: -(JOINTS as f64),
            buffer_size: 1_000_000,
            log_std_min: -5.0,
            log_std_max: 2.0,
            distance_scale: 0.01,
            critic_layer_norm: false,
            clearance_feature: false,
            wire_feature_range: 0.0,
        }
    }
}

/// Which algorithm `psac train` runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Algo {
    /// SAC from scratch (the paper's D-SAC baseline).
    Dsac,
    /// PSO-guided SAC (SPEC §7): the product's job, the default.
    #[default]
    Psac,
}

/// `[train]`: the online training loop of `psac train`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// `dsac` or `psac` (`psac train --algo` sets it).
    pub algo: Algo,
    /// Env steps (over all instances) of uniform random actions before the first update.
    pub learning_starts: usize,
    /// Gradient steps per vector step (the update-to-data ratio, per env.num_envs transitions).
    pub updates_per_step: usize,
    /// Write a checkpoint every this many epochs (and always at the end).
    pub checkpoint_every: usize,
    /// Evaluation episodes of `psac eval` (deterministic policy), and of the evaluations
    /// during training.
    pub eval_episodes: usize,
    /// Evaluate the deterministic policy every this many env steps during training (at the
    /// end of the epoch that reaches each multiple, and at the end of the run; 0: never): eval
    /// columns in the metrics and the best policy so far in `DIR/best.safetensors`.
    pub eval_every: usize,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            algo: Algo::Psac,
            learning_starts: 2048,
            updates_per_step: 4,
            checkpoint_every: 10,
            eval_episodes: 10,
            eval_every: 0,
        }
    }
}

/// `[psac]`: P-SAC's steps 1–2 (SPEC §7): PSO plans, the dataset D1, pre-training.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PsacConfig {
    /// Random-action transitions added to D1 in the buffer before pre-training.
    pub random_transitions: usize,
    /// Gradient steps on the filled buffer before online learning.
    pub pretrain_steps: usize,
    /// Keep D1 in a protected region of the buffer (never overwritten) during online learning.
    pub keep_dataset: bool,
    /// Swarms per scenario, each with its own seed: each gives its best plan to D1.
    pub plans: usize,
    /// Clearance (cm) P-SAC's plans keep beyond r_L + r_O + r_safe (the swarm's
    /// `pso.clearance_guard` is raised to it when smaller), so that a policy that tracks a
    /// plan with small errors stays clear.
    pub plan_margin: f64,
    /// D1's actions stay within ±this: the plans are resampled into waypoints at most
    /// `demo_action_max · env.step_size` apart per joint (a tanh policy cannot output ±1).
    pub demo_action_max: f64,
    /// Corrective demonstrations (DART-style) per waypoint of each plan: the waypoint
    /// perturbed, then actions that steer back onto the plan and follow it to the goal,
    /// kept only when they end in success without collision.
    pub perturb_count: usize,
    /// Standard deviation (rad, per joint) of those perturbations.
    pub perturb_scale: f64,
    /// Share of every minibatch drawn from D1 (RLPD's symmetric sampling; 0 = uniform over
    /// the whole buffer, the paper). Needs `keep_dataset`.
    pub demo_ratio: f64,
    /// Weight of the behaviour-cloning term on a minibatch's D1 rows (0 = off).
    pub bc_weight: f64,
    /// The BC weight falls linearly to 0 over this many online env steps (0 = constant).
    pub bc_decay_steps: usize,
    /// Clone a D1 row only where the critics value its action at least as much as the
    /// policy's (the Q-filter).
    pub q_filter: bool,
    /// The critic target of a D1 row is at least its Monte-Carlo return-to-go.
    pub mc_floor: bool,
    /// Pre-training fits the actor by behaviour cloning alone (with the critics as usual)
    /// instead of plain SAC steps.
    pub pretrain_bc: bool,
    /// After behaviour-cloning pre-training (`pretrain_bc`), the actor's Adam moments start
    /// over for online learning: the cloning's gradients do not set the first online steps'
    /// scale. No effect without `pretrain_bc`.
    pub actor_adam_reset: bool,
    /// α during pre-training and at the hand-over to online learning (held fixed during
    /// pre-training); 0 = α learns in pre-training as in online learning (the paper).
    pub pretrain_alpha: f64,
    /// Share of the episodes that restart from a D1 state instead of the start, falling
    /// linearly to 0 over `demo_reset_steps` online env steps (0 = never; CPU env only).
    /// Those episodes are left out of the success and outcome statistics.
    pub demo_reset: f64,
    /// Env steps over which the D1 restarts fade out.
    pub demo_reset_steps: usize,
}

impl Default for PsacConfig {
    fn default() -> Self {
        PsacConfig {
            random_transitions: 2048,
            pretrain_steps: 3000,
            keep_dataset: true,
            plans: 2,
            plan_margin: 1.0,
            demo_action_max: 0.9,
            perturb_count: 8,
            perturb_scale: 0.1,
            demo_ratio: 0.5,
            bc_weight: 4.0,
            bc_decay_steps: 0,
            q_filter: false,
            mc_floor: true,
            pretrain_bc: true,
            actor_adam_reset: true,
            pretrain_alpha: 0.01,
            demo_reset: 0.0,
            demo_reset_steps: 32_000,
        }
    }
}

/// `[run]`: reproducibility and output.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    /// Master seed of every random stream.
    pub seed: u64,
    /// Directory that receives the run's outputs and its resolved config.
    pub out_dir: PathBuf,
    /// Training budget: env steps over all instances.
    pub env_steps: usize,
    /// Env steps per epoch (one metrics row each; the last epoch may be shorter).
    pub epoch_env_steps: usize,
    /// CPU threads for the command's parallel work (the env, the swarms, the learner's
    /// matmuls); 0 = every core. A scheduler's grant goes here (`SLURM_CPUS_PER_TASK`, a
    /// Kubernetes CPU limit, Ray's `num_cpus`), so trials sharing a node do not oversubscribe
    /// it. Results do not depend on it.
    pub threads: usize,
}

impl Default for RunConfig {
    fn default() -> Self {
        RunConfig {
            seed: 0,
            out_dir: PathBuf::from("runs/psac"),
            env_steps: 64_000,
            epoch_env_steps: 3_200,
            threads: 0,
        }
    }
}
