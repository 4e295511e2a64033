//! The config's sections, one TOML section per struct, and their defaults (the paper scenario).

use crate::model::{DhRow, Robot, JOINTS};
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;
use std::path::PathBuf;

/// `[robot]`: a 6-joint arm as a standard DH table (SPEC §1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    /// A label for reports.
    pub name: String,
    /// Six DH rows `{ alpha, d, a, offset }` (rad, cm, cm, rad), base to tip.
    pub dh: Vec<DhRow>,
    /// Lower joint limits (rad, exclusive), one per joint.
    pub q_min: Vec<f64>,
    /// Upper joint limits (rad, exclusive), one per joint.
    pub q_max: Vec<f64>,
    /// Link capsule radius r_L (cm).
    pub link_radius: f64,
}

impl Default for RobotConfig {
    fn default() -> Self {
        RobotConfig {
            name: "puma560".into(),
            dh: Robot::puma560().dh.to_vec(),
            q_min: vec![-TAU; JOINTS],
            q_max: vec![TAU; JOINTS],
            link_radius: 5.0,
        }
    }
}

/// One wire in `[[scenario.wires]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WireConfig {
    /// One end point (cm).
    pub from: [f64; 3],
    /// The other end point (cm).
    pub to: [f64; 3],
    /// This wire's radius r_O (cm); `scenario.wire_radius` when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius: Option<f64>,
}

/// `[scenario]`: start, goal and obstacles (SPEC §2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScenarioConfig {
    /// Start configuration q_s (rad).
    pub start: Vec<f64>,
    /// Goal configuration q_g (rad).
    pub goal: Vec<f64>,
    /// Default wire radius r_O (cm), for wires that give none.
    pub wire_radius: f64,
    /// Safety margin r_safe (cm).
    pub safety_margin: f64,
    /// The wires (may be empty: an open scenario).
    pub wires: Vec<WireConfig>,
    /// How many scenarios a run plans or trains on (`psac pso --scenarios N` sets it).
    pub count: usize,
    /// `fixed`: every scenario is the one above; `random`: drawn from `[scenario.random]`.
    pub distribution: Distribution,
    /// The seeded scenario distribution used when `distribution = "random"`.
    pub random: RandomScenarioConfig,
}

/// Where a run's scenarios come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Distribution {
    /// The configured scenario, `count` times.
    #[default]
    Fixed,
    /// Drawn from `[scenario.random]`.
    Random,
}

/// How random starts and goals are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum StartGoal {
    /// The configured start and goal plus U(−spread, spread) per joint.
    #[default]
    Around,
    /// Uniform within the joint limits.
    Uniform,
}

/// `[scenario.random]`: a seeded scenario distribution. Draws whose start or goal touches a wire
/// (or that leave the limits) are rejected and redrawn; the rejections are reported.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RandomScenarioConfig {
    /// Seed of the scenario stream (separate from run.seed, so that training seeds share
    /// scenarios and a held-out set is just another seed).
    pub seed: u64,
    /// `around` the configured start/goal, or `uniform` within the joint limits.
    pub start_goal: StartGoal,
    /// Half-width (rad) of the per-joint perturbation for `around`.
    pub spread: f64,
    /// Fewest wires per scenario.
    pub wires_min: usize,
    /// Most wires per scenario.
    pub wires_max: usize,
    /// Lower corner of the box wire end points are drawn in (cm).
    pub wire_box_min: [f64; 3],
    /// Upper corner of that box (cm).
    pub wire_box_max: [f64; 3],
    /// Smallest wire radius (cm).
    pub wire_radius_min: f64,
    /// Largest wire radius (cm).
    pub wire_radius_max: f64,
    /// Give up after this many rejected draws in total.
    pub max_rejections: usize,
}

impl Default for RandomScenarioConfig {
    fn default() -> Self {
        RandomScenarioConfig {
            seed: 0,
            start_goal: StartGoal::Around,
            spread: 0.5,
            wires_min: 1,
            wires_max: 3,
            wire_box_min: [-100.0, -100.0, -20.0],
            wire_box_max: [100.0, 100.0, 80.0],
            wire_radius_min: 1.0,
            wire_radius_max: 4.0,
            max_rejections: 100_000,
        }
    }
}

impl Default for ScenarioConfig {
    fn default() -> Self {
        ScenarioConfig {
            start: vec![2.8369, 2.1575, 0.4422, 0.0, 0.5419, -0.3047],
            goal: vec![4.4077, 2.1575, 0.4422, 0.0, 0.5419, 1.2661],
            wire_radius: 3.0,
            safety_margin: 2.0,
            wires: vec![WireConfig {
                from: [-100.0, 30.0, 10.0],
                to: [100.0, 30.0, 10.0],
                radius: None,
            }],
            count: 1,
            distribution: Distribution::Fixed,
            random: RandomScenarioConfig::default(),
        }
    }
}

/// `[trajectory]`: the sextic family and the box PSO searches (SPEC §3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrajectoryConfig {
    /// θ̇(0) per joint (rad/s).
    pub start_velocity: Vec<f64>,
    /// θ̈(0) per joint (rad/s²).
    pub start_acceleration: Vec<f64>,
    /// θ̇(T) per joint (rad/s).
    pub goal_velocity: Vec<f64>,
    /// θ̈(T) per joint (rad/s²).
    pub goal_acceleration: Vec<f64>,
    /// Lower bound of each a_6.
    pub a6_min: f64,
    /// Upper bound of each a_6.
    pub a6_max: f64,
    /// Lower bound of the duration T (s).
    pub duration_min: f64,
    /// Upper bound of the duration T (s).
    pub duration_max: f64,
}

impl Default for TrajectoryConfig {
    fn default() -> Self {
        TrajectoryConfig {
            start_velocity: vec![0.0; JOINTS],
            start_acceleration: vec![0.0; JOINTS],
            goal_velocity: vec![0.0; JOINTS],
            goal_acceleration: vec![0.0; JOINTS],
            // The mid-path bump is a_6 T⁶/64: ±0.0128 · 5⁶/64 ≈ ±π at the longest T.
            a6_min: -0.0128,
            a6_max: 0.0128,
            duration_min: 2.0,
            duration_max: 5.0,
        }
    }
}

/// `[pso]`: particle swarm (SPEC §4) and its fitness (eq. 10).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PsoConfig {
    /// Particles per swarm.
    pub population: usize,
    /// Iterations per run.
    pub iterations: usize,
    /// Inertia weight w.
    pub inertia: f64,
    /// Cognitive coefficient c_1.
    pub c1: f64,
    /// Social coefficient c_2.
    pub c2: f64,
    /// Velocity clamp as a fraction of each dimension's range.
    pub velocity_clamp: f64,
    /// Trajectory samples K in the fitness (both ends included).
    pub samples: usize,
    /// η_1: weight of Σ Δθ (per rad).
    pub eta1: f64,
    /// η_2: weight of ΔL (per cm).
    pub eta2: f64,
    /// Graded-penalty weight per cm of the worst penetration; 0 keeps the paper's eq. 10.
    pub penalty: f64,
    /// Stop early when no swarm's best improved by more than this (relative) over `patience`
    /// iterations; 0 runs every iteration.
    pub tolerance: f64,
    /// Iterations the tolerance is measured over.
    pub patience: usize,
    /// Iterations between progress reports (the only host read-backs during a run).
    pub report_every: usize,
    /// Extra clearance (cm) the optimiser demands beyond r_L + r_O + r_safe, so that a plan
    /// checked at K samples in float32 stays collision-free along the whole path in float64
    /// (between samples the paper plan dips ~0.013 cm below its sampled clearance).
    pub clearance_guard: f64,
}

impl Default for PsoConfig {
    fn default() -> Self {
        PsoConfig {
            population: 200,
            iterations: 100,
            inertia: 0.6,
            c1: 2.0,
            c2: 2.0,
            velocity_clamp: 0.2,
            samples: 64,
            eta1: 1.0,
            eta2: 0.01,
            penalty: 0.0,
            tolerance: 0.0,
            patience: 20,
            report_every: 10,
            clearance_guard: 0.05,
        }
    }
}

/// `[env]`: environment dynamics, what the agent observes and the success tolerance (SPEC §5;
/// the reward's terms are `[reward]`, [`crate::model::RewardTerms`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvConfig {
    /// Number of environment instances stepping together.
    pub num_envs: usize,
    /// α_s in q ← q + α_s Δq (rad per unit action).
    pub step_size: f64,
    /// ε: success when ‖q − q_g‖₂ < ε (rad).
    pub success_tolerance: f64,
    /// Episode length limit (steps); reaching it truncates, it does not terminate.
    pub max_episode_steps: usize,
    /// Observed link–wire distances are capped here (cm): the observation of a scenario with
    /// no wire, or a wire farther away, reads this value.
    pub distance_cap: f64,
    /// Each episode starts at the scenario's start plus U(−start_noise, start_noise) per
    /// joint (rad; 0 = the exact start). CPU environment only.
    pub start_noise: f64,
    /// What the agent observes: `"paper"` (the paper's 30 values), `"extended"` (those, then
    /// per link the vector towards its nearest wire, as long as the link's margin to it, capped
    /// at `distance_cap`: 48 values) or `"gradient"` (those, then per joint the derivative of
    /// the smallest link margin, cm/rad: 54 values).
    pub observation: crate::model::Observation,
    /// Beyond the paper: the safety shield's margin s (cm beyond r_L + r_O + r_safe; 0 = off).
    /// Before a step, the smallest link margin m and its gradient g over the joints are taken
    /// at the current configuration; when m + g · Δq < s, the step Δq is moved along g by the
    /// least that makes it s (then clipped to the action space), as a robot controller's
    /// collision guard would. The agent's action is stored as it chose it.
    pub shield_margin: f64,
    /// The training env on the CPU (`--device cpu`): `"f64"`, the float64 model instance by
    /// instance (the reference, bit-exact with the committed golden outputs), or `"simd"`,
    /// the vectorised float32 engine (`crate::env::simd`, 16 instances per instruction; no
    /// shield, no gradient observation). The learner, not the env, bounds training on the
    /// CPU, so the default is the reference; sweeps over thousands of instances gain from
    /// `"simd"`.
    pub cpu_engine: CpuEngine,
}

/// `env.cpu_engine`: which CPU implementation steps the training env.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CpuEngine {
    /// The float64 model, instance by instance.
    #[default]
    F64,
    /// The vectorised float32 engine.
    Simd,
}

impl Default for EnvConfig {
    fn default() -> Self {
        EnvConfig {
            num_envs: 16,
            step_size: 0.05,
            success_tolerance: 0.05,
            max_episode_steps: 200,
            distance_cap: 200.0,
            start_noise: 0.0,
            observation: crate::model::Observation::Paper,
            shield_margin: 0.0,
            cpu_engine: CpuEngine::F64,
        }
    }
}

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
