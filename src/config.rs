//! Typed run configuration: one TOML section per struct, defaults in one place.
//!
//! Each `Default` impl below is the paper scenario (SPEC §1–7 with its [choice] values), and
//! `configs/paper.toml` spells the same values out (a test keeps them equal). A config is loaded
//! as TOML, `--set section.key=value` overrides are applied to the TOML tree, the tree is
//! deserialized with `deny_unknown_fields` (errors name the key path), and [`Config::validate`]
//! checks every value, naming the field, the value and what is allowed: ranges, the ranges of
//! the integer types the engine later narrows a value to (no silent wrap-around), and the run's
//! estimated memory against what the machine offers ([`Config::memory_estimate_for`]).

use crate::model::{self, DhRow, Robot, Wire, JOINTS};
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;
use std::fmt;
use std::path::{Path, PathBuf};

/// A whole run's configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// The arm: DH table, joint limits, link radius.
    pub robot: RobotConfig,
    /// Start, goal and obstacles.
    pub scenario: ScenarioConfig,
    /// The sextic trajectory family PSO searches.
    pub trajectory: TrajectoryConfig,
    /// Particle swarm and its fitness.
    pub pso: PsoConfig,
    /// Environment dynamics and reward.
    pub env: EnvConfig,
    /// Soft actor-critic learner.
    pub sac: SacConfig,
    /// The training loop.
    pub train: TrainConfig,
    /// P-SAC's pre-fill and pre-training (SPEC §7).
    pub psac: PsacConfig,
    /// Seed and output location.
    pub run: RunConfig,
}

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

/// `[env]`: environment dynamics and the region-guided reward (SPEC §5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvConfig {
    /// Number of environment instances stepping together.
    pub num_envs: usize,
    /// α_s in q ← q + α_s Δq (rad per unit action).
    pub step_size: f64,
    /// ε: success when ‖q − q_g‖₂ < ε (rad).
    pub success_tolerance: f64,
    /// R_suc.
    pub reward_success: f64,
    /// R_out.
    pub reward_out_of_range: f64,
    /// R_ob.
    pub reward_collision: f64,
    /// r⁻, added to r_q when a step makes no progress.
    pub reward_no_progress: f64,
    /// The gain k in α_1 = k / clip(|q − q_g|/π, lo, hi).
    pub guide_gain: f64,
    /// The clip's lower bound lo.
    pub guide_clip_min: f64,
    /// The clip's upper bound hi.
    pub guide_clip_max: f64,
    /// Episode length limit (steps); reaching it truncates, it does not terminate.
    pub max_episode_steps: usize,
    /// Observed link–wire distances are capped here (cm): the observation of a scenario with
    /// no wire, or a wire farther away, reads this value.
    pub distance_cap: f64,
    /// Each episode starts at the scenario's start plus U(−start_noise, start_noise) per
    /// joint (rad; 0 = the exact start). CPU environment only.
    pub start_noise: f64,
}

impl Default for EnvConfig {
    fn default() -> Self {
        EnvConfig {
            num_envs: 16,
            step_size: 0.05,
            success_tolerance: 0.05,
            reward_success: 200.0,
            reward_out_of_range: -100.0,
            reward_collision: -100.0,
            reward_no_progress: -1.0,
            guide_gain: 5.0,
            guide_clip_min: 0.08,
            guide_clip_max: 1.0,
            max_episode_steps: 200,
            distance_cap: 200.0,
            start_noise: 0.0,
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
        }
    }
}

/// Which algorithm `psac train` runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Algo {
    /// SAC from scratch (the paper's D-SAC baseline).
    #[default]
    Dsac,
    /// PSO-guided SAC (SPEC §7).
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
            algo: Algo::Dsac,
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
}

impl Default for RunConfig {
    fn default() -> Self {
        RunConfig {
            seed: 0,
            out_dir: PathBuf::from("runs/psac"),
            env_steps: 64_000,
            epoch_env_steps: 3_200,
        }
    }
}

/// Why a config could not be used.
#[derive(Debug)]
pub enum ConfigError {
    /// The file could not be read.
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The TOML is malformed, has an unknown key or a value of the wrong type.
    Parse { origin: String, message: String },
    /// A `--set` override is malformed or addresses nothing.
    Override { arg: String, message: String },
    /// Values are out of range; one message per problem.
    Invalid(Vec<String>),
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ConfigError::Io { path, source } => {
                write!(f, "cannot read config {}: {source}", path.display())
            }
            ConfigError::Parse { origin, message } => write!(f, "{origin}: {message}"),
            ConfigError::Override { arg, message } => write!(f, "--set {arg}: {message}"),
            ConfigError::Invalid(list) => {
                write!(f, "invalid config:")?;
                for m in list {
                    write!(f, "\n  {m}")?;
                }
                Ok(())
            }
        }
    }
}

impl std::error::Error for ConfigError {}

impl Config {
    /// Loads `path` (or the built-in paper defaults when `None`), applies `--set` overrides and
    /// validates the result.
    pub fn load(path: Option<&Path>, overrides: &[String]) -> Result<Config, ConfigError> {
        let (text, origin) = match path {
            Some(p) => (
                std::fs::read_to_string(p).map_err(|source| ConfigError::Io {
                    path: p.to_path_buf(),
                    source,
                })?,
                p.display().to_string(),
            ),
            None => (String::new(), "built-in defaults".to_string()),
        };
        let config = Self::from_toml_str(&text, &origin, overrides)?;
        config.validate()?;
        Ok(config)
    }

    /// Parses TOML text and applies overrides, without validating values.
    pub fn from_toml_str(
        text: &str,
        origin: &str,
        overrides: &[String],
    ) -> Result<Config, ConfigError> {
        Self::from_layers(&[(text, origin)], origin, overrides)
    }

    /// A config file `overlay` laid over `base` (its keys replace the base's), then the
    /// overrides, validated: a method of `psac compare --method`.
    pub fn from_toml_layers(
        base: &str,
        overlay: &str,
        origin: &str,
        overrides: &[String],
    ) -> Result<Config, ConfigError> {
        let c = Self::from_layers(&[(base, origin), (overlay, origin)], origin, overrides)?;
        c.validate()?;
        Ok(c)
    }

    fn from_layers(
        layers: &[(&str, &str)],
        origin: &str,
        overrides: &[String],
    ) -> Result<Config, ConfigError> {
        // Start from the defaults so that overrides can address any key, even one the file
        // leaves out (`--set scenario.start.0=1.0`); unknown keys survive the merge and are
        // rejected below.
        let mut table = toml::Table::try_from(Config::default()).expect("defaults serialise");
        for (text, from) in layers {
            let file: toml::Table =
                text.parse()
                    .map_err(|e: toml::de::Error| ConfigError::Parse {
                        origin: from.to_string(),
                        message: e.to_string().trim_end().to_string(),
                    })?;
            merge(&mut table, file);
        }
        for arg in overrides {
            apply_override(&mut table, arg)?;
        }
        let value = toml::Value::Table(table);
        serde_path_to_error::deserialize(value).map_err(|e| {
            let path = e.path().to_string();
            ConfigError::Parse {
                origin: origin.to_string(),
                message: if path == "." {
                    e.into_inner().to_string()
                } else {
                    format!("key `{path}`: {}", e.into_inner())
                },
            }
        })
    }

    /// The resolved config as TOML (what every run saves beside its outputs).
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("a Config always serialises")
    }

    /// D1 rows in every P-SAC minibatch: round(psac.demo_ratio · sac.batch_size).
    pub fn demo_rows(&self) -> usize {
        (self.psac.demo_ratio * self.sac.batch_size as f64).round() as usize
    }

    /// Checks every value; all problems are reported together.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let mut v = Validator::default();
        self.validate_values(&mut v);
        self.validate_ranges(&mut v);
        self.validate_memory(&mut v, available_memory());
        if v.errors.is_empty() {
            // Geometry is only meaningful once the numbers themselves are sane.
            self.validate_clearance(&mut v);
        }
        if v.errors.is_empty() {
            Ok(())
        } else {
            Err(ConfigError::Invalid(v.errors))
        }
    }

    fn validate_values(&self, v: &mut Validator) {
        let r = &self.robot;
        if r.dh.len() != JOINTS {
            v.fail(
                "robot.dh",
                format!("{} rows", r.dh.len()),
                "exactly 6 rows (one per joint)",
            );
        }
        for (i, row) in r.dh.iter().enumerate() {
            for (name, x) in [
                ("alpha", row.alpha),
                ("d", row.d),
                ("a", row.a),
                ("offset", row.offset),
            ] {
                v.finite(&format!("robot.dh[{i}].{name}"), x);
            }
        }
        v.joint_vec("robot.q_min", &r.q_min);
        v.joint_vec("robot.q_max", &r.q_max);
        if r.q_min.len() == JOINTS && r.q_max.len() == JOINTS {
            for i in 0..JOINTS {
                if r.q_min[i].is_finite() && r.q_max[i].is_finite() && r.q_min[i] >= r.q_max[i] {
                    v.fail(
                        &format!("robot.q_min[{i}]"),
                        r.q_min[i],
                        format!("less than robot.q_max[{i}] = {}", r.q_max[i]),
                    );
                }
            }
        }
        v.non_negative("robot.link_radius", r.link_radius);

        let s = &self.scenario;
        for (name, q) in [("scenario.start", &s.start), ("scenario.goal", &s.goal)] {
            if v.joint_vec(name, q) && r.q_min.len() == JOINTS && r.q_max.len() == JOINTS {
                for (i, (&x, (&lo, &hi))) in q.iter().zip(r.q_min.iter().zip(&r.q_max)).enumerate()
                {
                    if x <= lo || x >= hi {
                        v.fail(
                            &format!("{name}[{i}]"),
                            x,
                            format!("inside the joint limits ({lo}, {hi}) (exclusive)"),
                        );
                    }
                }
            }
        }
        if s.start == s.goal && s.start.len() == JOINTS {
            v.fail(
                "scenario.goal",
                fmt_vec(&s.goal),
                "a configuration different from scenario.start",
            );
        }
        v.non_negative("scenario.wire_radius", s.wire_radius);
        v.non_negative("scenario.safety_margin", s.safety_margin);
        for (w, wire) in s.wires.iter().enumerate() {
            for c in 0..3 {
                v.finite(&format!("scenario.wires[{w}].from[{c}]"), wire.from[c]);
                v.finite(&format!("scenario.wires[{w}].to[{c}]"), wire.to[c]);
            }
            if let Some(radius) = wire.radius {
                v.non_negative(&format!("scenario.wires[{w}].radius"), radius);
            }
        }

        v.at_least("scenario.count", s.count, 1);
        let r = &s.random;
        if !(r.spread.is_finite() && r.spread >= 0.0) {
            v.fail(
                "scenario.random.spread",
                r.spread,
                "a finite number >= 0 (rad)",
            );
        }
        if r.wires_min > r.wires_max {
            v.fail(
                "scenario.random.wires_min",
                r.wires_min,
                format!("at most scenario.random.wires_max = {}", r.wires_max),
            );
        }
        for c in 0..3 {
            let (lo, hi) = (r.wire_box_min[c], r.wire_box_max[c]);
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                v.fail(
                    &format!("scenario.random.wire_box_min[{c}]"),
                    lo,
                    format!("finite and less than scenario.random.wire_box_max[{c}] = {hi}"),
                );
            }
        }
        if v.non_negative("scenario.random.wire_radius_min", r.wire_radius_min)
            && v.non_negative("scenario.random.wire_radius_max", r.wire_radius_max)
            && r.wire_radius_min > r.wire_radius_max
        {
            v.fail(
                "scenario.random.wire_radius_min",
                r.wire_radius_min,
                format!(
                    "at most scenario.random.wire_radius_max = {}",
                    r.wire_radius_max
                ),
            );
        }
        v.at_least("scenario.random.max_rejections", r.max_rejections, 1);

        let t = &self.trajectory;
        v.joint_vec("trajectory.start_velocity", &t.start_velocity);
        v.joint_vec("trajectory.start_acceleration", &t.start_acceleration);
        v.joint_vec("trajectory.goal_velocity", &t.goal_velocity);
        v.joint_vec("trajectory.goal_acceleration", &t.goal_acceleration);
        if v.finite("trajectory.a6_min", t.a6_min)
            && v.finite("trajectory.a6_max", t.a6_max)
            && t.a6_min >= t.a6_max
        {
            v.fail(
                "trajectory.a6_min",
                t.a6_min,
                format!("less than trajectory.a6_max = {}", t.a6_max),
            );
        }
        if v.positive("trajectory.duration_min", t.duration_min)
            && v.positive("trajectory.duration_max", t.duration_max)
            && t.duration_min >= t.duration_max
        {
            v.fail(
                "trajectory.duration_min",
                t.duration_min,
                format!("less than trajectory.duration_max = {}", t.duration_max),
            );
        }

        let p = &self.pso;
        v.at_least("pso.population", p.population, 1);
        v.at_least("pso.iterations", p.iterations, 1);
        v.non_negative("pso.inertia", p.inertia);
        v.non_negative("pso.c1", p.c1);
        v.non_negative("pso.c2", p.c2);
        if !(p.velocity_clamp > 0.0 && p.velocity_clamp <= 1.0) {
            v.fail(
                "pso.velocity_clamp",
                p.velocity_clamp,
                "a fraction in (0, 1] of each range",
            );
        }
        v.at_least("pso.samples", p.samples, 2);
        let e1 = v.non_negative("pso.eta1", p.eta1);
        let e2 = v.non_negative("pso.eta2", p.eta2);
        if e1 && e2 && p.eta1 + p.eta2 <= 0.0 {
            v.fail("pso.eta1", p.eta1, "pso.eta1 and pso.eta2 not both zero");
        }
        v.non_negative("pso.penalty", p.penalty);
        v.non_negative("pso.tolerance", p.tolerance);
        v.at_least("pso.patience", p.patience, 1);
        v.at_least("pso.report_every", p.report_every, 1);
        v.non_negative("pso.clearance_guard", p.clearance_guard);

        let e = &self.env;
        v.at_least("env.num_envs", e.num_envs, 1);
        v.positive("env.step_size", e.step_size);
        v.positive("env.success_tolerance", e.success_tolerance);
        v.finite("env.reward_success", e.reward_success);
        v.finite("env.reward_out_of_range", e.reward_out_of_range);
        v.finite("env.reward_collision", e.reward_collision);
        v.finite("env.reward_no_progress", e.reward_no_progress);
        v.positive("env.guide_gain", e.guide_gain);
        if v.positive("env.guide_clip_min", e.guide_clip_min)
            && v.positive("env.guide_clip_max", e.guide_clip_max)
            && e.guide_clip_min > e.guide_clip_max
        {
            v.fail(
                "env.guide_clip_min",
                e.guide_clip_min,
                format!("at most env.guide_clip_max = {}", e.guide_clip_max),
            );
        }
        v.at_least("env.max_episode_steps", e.max_episode_steps, 1);
        v.positive("env.distance_cap", e.distance_cap);

        let a = &self.sac;
        if !(a.gamma >= 0.0 && a.gamma < 1.0) {
            v.fail("sac.gamma", a.gamma, "a discount in [0, 1)");
        }
        if !(a.tau > 0.0 && a.tau <= 1.0) {
            v.fail("sac.tau", a.tau, "a Polyak coefficient in (0, 1]");
        }
        v.at_least("sac.batch_size", a.batch_size, 1);
        if a.hidden.is_empty() || a.hidden.contains(&0) {
            v.fail(
                "sac.hidden",
                format!("{:?}", a.hidden),
                "one or more layer widths, each at least 1",
            );
        }
        v.positive("sac.actor_lr", a.actor_lr);
        v.positive("sac.critic_lr", a.critic_lr);
        v.positive("sac.alpha_lr", a.alpha_lr);
        v.positive("sac.initial_alpha", a.initial_alpha);
        v.finite("sac.target_entropy", a.target_entropy);
        if a.buffer_size < a.batch_size.max(1) {
            v.fail(
                "sac.buffer_size",
                a.buffer_size,
                format!("at least sac.batch_size = {}", a.batch_size),
            );
        }

        if !(a.log_std_min.is_finite()
            && a.log_std_max.is_finite()
            && a.log_std_min < a.log_std_max)
        {
            v.fail(
                "sac.log_std_min",
                a.log_std_min,
                format!("finite and less than sac.log_std_max = {}", a.log_std_max),
            );
        }
        v.positive("sac.distance_scale", a.distance_scale);

        v.non_negative("env.start_noise", e.start_noise);

        let p = &self.psac;
        v.at_least("psac.plans", p.plans, 1);
        v.non_negative("psac.plan_margin", p.plan_margin);
        if !(p.demo_action_max > 0.0 && p.demo_action_max <= 1.0) {
            v.fail("psac.demo_action_max", p.demo_action_max, "in (0, 1]");
        }
        v.non_negative("psac.perturb_scale", p.perturb_scale);
        if v.d1_share("psac.demo_ratio", p.demo_ratio, p.keep_dataset)
            && p.demo_ratio > 0.0
            && self.demo_rows() == 0
        {
            v.fail(
                "psac.demo_ratio",
                p.demo_ratio,
                format!(
                    "0, or large enough that demo_ratio · sac.batch_size = {} rounds to at least one row",
                    p.demo_ratio * self.sac.batch_size as f64
                ),
            );
        }
        v.non_negative("psac.bc_weight", p.bc_weight);
        if (p.bc_weight > 0.0 || p.pretrain_bc || p.mc_floor) && p.demo_ratio == 0.0 {
            v.fail(
                "psac.demo_ratio",
                p.demo_ratio,
                "> 0 when psac.bc_weight > 0, psac.pretrain_bc or psac.mc_floor (they act on a minibatch's D1 rows)",
            );
        }
        v.non_negative("psac.pretrain_alpha", p.pretrain_alpha);
        v.d1_share("psac.demo_reset", p.demo_reset, p.keep_dataset);
        if p.demo_reset > 0.0 {
            v.at_least("psac.demo_reset_steps", p.demo_reset_steps, 1);
        }

        let t = &self.train;
        v.at_least("train.checkpoint_every", t.checkpoint_every, 1);
        v.at_least("train.eval_episodes", t.eval_episodes, 1);

        if self.run.out_dir.as_os_str().is_empty() {
            v.fail("run.out_dir", "\"\"", "a directory path");
        }
        v.at_least("run.env_steps", self.run.env_steps, 1);
        v.at_least("run.epoch_env_steps", self.run.epoch_env_steps, 1);
    }

    /// Integers that the engine later narrows (`as u32` for the kernels' uniforms, indices and
    /// counters, `as i32` for Adam's step exponent) must fit the narrow type, so that nothing
    /// wraps around silently.
    fn validate_ranges(&self, v: &mut Validator) {
        const U32: u64 = u32::MAX as u64;
        let e = &self.env;
        v.at_most(
            "env.num_envs",
            e.num_envs,
            U32,
            "instances are indexed in u32 by the env and its kernel",
        );
        v.at_most(
            "env.max_episode_steps",
            e.max_episode_steps,
            U32,
            "the episode step counter is a u32",
        );
        let s = &self.scenario;
        v.at_most(
            "scenario.count",
            s.count,
            U32,
            "scenarios are indexed in u32 by the kernels",
        );
        let p = &self.pso;
        if v.at_most(
            "pso.population",
            p.population,
            U32,
            "particles are indexed in u32 by the swarm kernels and the CPU twin's random streams",
        ) && s.count as u64 <= U32
        {
            let particles = (p.population as u128) * (s.count as u128);
            if particles > U32 as u128 && s.count > 0 {
                v.fail(
                    "pso.population",
                    p.population,
                    format!(
                        "at most {} with scenario.count = {}: pso.population · scenario.count = \
                         {particles} particles, more than {U32} (particles are indexed in u32)",
                        U32 / s.count as u64,
                        s.count
                    ),
                );
            }
        }
        v.at_most(
            "pso.iterations",
            p.iterations,
            U32,
            "the swarms' iteration counter is a u32",
        );
        v.at_most(
            "pso.samples",
            p.samples,
            U32,
            "the fitness kernel's sample count is a u32",
        );
        // Every scenario's wires are laid end to end in one buffer with u32 offsets.
        let (per_scenario, key) = match s.distribution {
            Distribution::Fixed => (s.wires.len(), "scenario.wires"),
            Distribution::Random => (s.random.wires_max, "scenario.random.wires_max"),
        };
        let wires = (per_scenario as u128) * (s.count as u128);
        if wires > U32 as u128 {
            v.fail(
                key,
                per_scenario,
                format!(
                    "at most {} wires per scenario with scenario.count = {}: {wires} wires in all, \
                     more than {U32} (wire offsets are u32)",
                    U32 / s.count.max(1) as u64,
                    s.count
                ),
            );
        }
        v.at_most(
            "psac.perturb_count",
            self.psac.perturb_count,
            U32,
            "corrective episodes are indexed in u32",
        );
        // Adam's bias correction raises β to the step count as an i32.
        const I32: u128 = i32::MAX as u128;
        let t = &self.train;
        if e.num_envs > 0 {
            let updates = self.gradient_steps();
            if updates > I32 {
                v.fail(
                    "train.updates_per_step",
                    t.updates_per_step,
                    format!(
                        "small enough that the run's gradient steps (⌈run.env_steps / \
                         env.num_envs⌉ · train.updates_per_step + psac.pretrain_steps = {updates}) \
                         stay at most {I32} (Adam's step count is an i32 exponent)"
                    ),
                );
            }
        }
    }

    /// Refuses a config whose [`Config::memory_estimate_for`] one learner exceeds the memory
    /// `available` (none: the machine does not say, nothing is checked).
    fn validate_memory(&self, v: &mut Validator, available: Option<Available>) {
        if let Some(m) = available.and_then(|a| self.memory_problem(1, &a)) {
            v.errors.push(m);
        }
    }

    /// Gradient steps of a run, at most: ⌈run.env_steps / env.num_envs⌉ vector steps times
    /// `train.updates_per_step`, plus P-SAC's `psac.pretrain_steps`.
    fn gradient_steps(&self) -> u128 {
        let vector_steps = (self.run.env_steps as u128).div_ceil(self.env.num_envs.max(1) as u128);
        let pretrain = if self.train.algo == Algo::Psac {
            self.psac.pretrain_steps as u128
        } else {
            0
        };
        vector_steps * self.train.updates_per_step as u128 + pretrain
    }

    /// The start and goal must be collision-free: a planner must never "solve" a scenario whose
    /// ends already touch a wire (SPEC §2 [choice]).
    fn validate_clearance(&self, v: &mut Validator) {
        let robot = self.robot_model();
        let wires = self.wires();
        for (name, q) in [
            ("scenario.start", &self.scenario.start),
            ("scenario.goal", &self.scenario.goal),
        ] {
            let q: [f64; JOINTS] = q.as_slice().try_into().expect("validated length");
            let c = model::link_clearance(
                &robot.joint_points(&q),
                &wires,
                self.robot.link_radius,
                self.scenario.safety_margin,
            );
            for i in 0..JOINTS {
                if c.margin[i] < 0.0 {
                    let w = c.nearest_wire[i].expect("a negative margin has a wire");
                    let threshold =
                        self.robot.link_radius + wires[w].radius + self.scenario.safety_margin;
                    v.errors.push(format!(
                        "{name}: link {} is too close to scenario.wires[{w}]: distance {:.2} < \
                         threshold {:.2} cm (r_L {} + r_O {} + r_safe {}); choose a collision-free \
                         {name} or smaller radii",
                        i + 1,
                        c.margin[i] + threshold,
                        threshold,
                        self.robot.link_radius,
                        wires[w].radius,
                        self.scenario.safety_margin,
                    ));
                }
            }
        }
    }

    /// The arm as a model object (call after validation).
    pub fn robot_model(&self) -> Robot {
        Robot {
            dh: self
                .robot
                .dh
                .as_slice()
                .try_into()
                .expect("validated: 6 DH rows"),
        }
    }

    /// The wires with their radii resolved.
    pub fn wires(&self) -> Vec<Wire> {
        self.scenario
            .wires
            .iter()
            .map(|w| Wire {
                from: w.from,
                to: w.to,
                radius: w.radius.unwrap_or(self.scenario.wire_radius),
            })
            .collect()
    }

    /// Start configuration as an array (call after validation).
    pub fn start(&self) -> [f64; JOINTS] {
        joints(&self.scenario.start)
    }

    /// Goal configuration as an array (call after validation).
    pub fn goal(&self) -> [f64; JOINTS] {
        joints(&self.scenario.goal)
    }

    /// Fitness parameters of the configured scenario (call after validation).
    pub fn fitness_params(&self) -> model::FitnessParams {
        let t = &self.trajectory;
        model::FitnessParams {
            robot: self.robot_model(),
            link_radius: self.robot.link_radius,
            safety_margin: self.scenario.safety_margin,
            start: self.start(),
            goal: self.goal(),
            end_derivatives: std::array::from_fn(|i| {
                [
                    t.start_velocity[i],
                    t.start_acceleration[i],
                    t.goal_velocity[i],
                    t.goal_acceleration[i],
                ]
            }),
            wires: self.wires(),
            samples: self.pso.samples,
            eta_joint: self.pso.eta1,
            eta_path: self.pso.eta2,
            penalty: self.pso.penalty,
        }
    }

    /// Reward parameters (call after validation).
    pub fn reward_params(&self) -> model::RewardParams {
        let e = &self.env;
        model::RewardParams {
            robot: self.robot_model(),
            q_min: joints(&self.robot.q_min),
            q_max: joints(&self.robot.q_max),
            link_radius: self.robot.link_radius,
            safety_margin: self.scenario.safety_margin,
            success_tolerance: e.success_tolerance,
            reward_success: e.reward_success,
            reward_out_of_range: e.reward_out_of_range,
            reward_collision: e.reward_collision,
            reward_no_progress: e.reward_no_progress,
            guide_gain: e.guide_gain,
            guide_clip_min: e.guide_clip_min,
            guide_clip_max: e.guide_clip_max,
        }
    }
}

/// Bytes per environment instance besides the actor's activations: the CPU env's state (30
/// float64 observations, a u32 step count, a float64 return, a u64 episode count, a u32
/// scenario index: 264) and one step's transients (the float64 next and reset observations:
/// 480; the float32 observations the agent sees and the true next ones: 240; the action, the
/// reward, the flags and the finished episode: 48; the transition as tensors, 68 floats: 272).
pub const ENV_INSTANCE_BYTES: u64 = 264 + 480 + 240 + 48 + 272;

/// Floats in one replay row: s and s' (30 each), a (6), r and terminated.
pub const REPLAY_ROW_FLOATS: u64 = 2 * OBS + ACT + 2;

/// Bytes per particle: x, v and the personal best (7 float32 each), the personal best's
/// fitness, the fitness result (48 bytes on the device) and the particle's scenario index.
pub const PARTICLE_BYTES: u64 = 3 * 7 * 4 + 4 + 48 + 4;

/// Bytes per scenario besides its wires (start, goal, the fitness parameters and the env's,
/// kernels' and swarms' copies), and per wire of a scenario (its float64 end points and radius
/// and the kernels' float32 copy, in each copy).
pub const SCENARIO_BYTES: u64 = 1024;
/// See [`SCENARIO_BYTES`].
pub const WIRE_BYTES: u64 = 128;

/// Network evaluations an update keeps activations and gradients of, times the copies each
/// keeps (layer inputs, outputs, gradients): the actor on s and s', both critics on (s, a),
/// (s', a') and (s, ã), the target critics on (s', a').
pub const UPDATE_ACTIVATION_COPIES: u64 = 8 * 3;

const OBS: u64 = crate::env::OBS as u64;
const ACT: u64 = JOINTS as u64;

/// A run's memory, estimated from its config by part (bytes; see [`Config::memory_estimate_for`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MemoryEstimate {
    /// The environment instances (`env.num_envs`, and the actor over them: `sac.hidden`).
    pub env: u64,
    /// The replay rings (`sac.buffer_size`, capped by `run.env_steps`).
    pub replay: u64,
    /// The networks' weights, gradients, Adam moments and target critics (`sac.hidden`).
    pub networks: u64,
    /// One update's minibatch and activations (`sac.batch_size` × `sac.hidden`).
    pub minibatch: u64,
    /// The particles (`pso.population` × `scenario.count`).
    pub swarms: u64,
    /// The scenarios and their wires (`scenario.count`).
    pub scenarios: u64,
}

impl MemoryEstimate {
    /// The sum of the parts (saturating).
    pub fn total(&self) -> u64 {
        self.parts()
            .iter()
            .fold(0u64, |t, (_, _, b)| t.saturating_add(*b))
    }

    /// `(part, the keys that drive it, bytes)`, largest first.
    pub fn parts(&self) -> Vec<(&'static str, &'static str, u64)> {
        let mut p = vec![
            ("env", "env.num_envs", self.env),
            ("replay", "sac.buffer_size", self.replay),
            ("networks", "sac.hidden", self.networks),
            ("minibatch", "sac.batch_size", self.minibatch),
            ("swarms", "pso.population", self.swarms),
            ("scenarios", "scenario.count", self.scenarios),
        ];
        p.sort_by_key(|x| std::cmp::Reverse(x.2));
        p
    }
}

/// What the machine offers a run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Available {
    /// Bytes.
    pub bytes: u64,
    /// Where the figure comes from (for messages).
    pub source: String,
}

/// The memory this machine offers a new run: `MemAvailable` of `/proc/meminfo` (`MemTotal`
/// where the kernel gives no `MemAvailable`), or the cgroup v2 limit `memory.max` when that is
/// smaller (a container, a Slurm job); `None` when neither can be read (nothing is checked).
pub fn available_memory() -> Option<Available> {
    let meminfo = std::fs::read_to_string("/proc/meminfo").ok();
    let field = |name: &str| -> Option<u64> {
        meminfo.as_deref()?.lines().find_map(|l| {
            let rest = l.strip_prefix(name)?.strip_prefix(':')?.trim();
            let kb: u64 = rest
                .strip_suffix("kB")
                .unwrap_or(rest)
                .trim()
                .parse()
                .ok()?;
            Some(kb.saturating_mul(1024))
        })
    };
    let mut best = match (field("MemAvailable"), field("MemTotal")) {
        (Some(b), _) => Some(Available {
            bytes: b,
            source: "MemAvailable in /proc/meminfo".into(),
        }),
        (None, Some(b)) => Some(Available {
            bytes: b,
            source: "MemTotal in /proc/meminfo".into(),
        }),
        _ => None,
    };
    let cgroup = std::fs::read_to_string("/sys/fs/cgroup/memory.max")
        .ok()
        .and_then(|t| t.trim().parse::<u64>().ok());
    if let Some(limit) = cgroup {
        if best.as_ref().is_none_or(|b| limit < b.bytes) {
            best = Some(Available {
                bytes: limit,
                source: "the cgroup limit /sys/fs/cgroup/memory.max".into(),
            });
        }
    }
    best
}

/// `bytes` in decimal units, e.g. `24.0 GB`.
pub fn format_bytes(bytes: u64) -> String {
    const UNITS: [&str; 7] = ["B", "kB", "MB", "GB", "TB", "PB", "EB"];
    let mut x = bytes as f64;
    let mut u = 0;
    while x >= 1000.0 && u + 1 < UNITS.len() {
        x /= 1000.0;
        u += 1;
    }
    if u == 0 {
        format!("{bytes} B")
    } else {
        format!("{x:.1} {}", UNITS[u])
    }
}

/// The message refusing `what`, which needs an estimated `bytes`, when that is more than
/// `available` (a pure function: see [`check_memory`]).
pub fn memory_problem(what: &str, bytes: u64, available: &Available) -> Option<String> {
    (bytes > available.bytes).then(|| {
        format!(
            "{what}: needs an estimated {} of memory, more than the {} this machine offers ({})",
            format_bytes(bytes),
            format_bytes(available.bytes),
            available.source
        )
    })
}

/// Refuses (exit 2) `what` needing an estimated `bytes` of memory when that is more than this
/// machine offers ([`available_memory`]; unknown: accepted). For sizes that do not come from a
/// config key, e.g. `check_memory("--envs 100000000", n * env_bytes)`.
pub fn check_memory(what: &str, bytes: u64) -> Result<(), ConfigError> {
    match available_memory().and_then(|a| memory_problem(what, bytes, &a)) {
        Some(m) => Err(ConfigError::Invalid(vec![m])),
        None => Ok(()),
    }
}

/// The product of `xs` in u128, saturating.
fn mul(xs: &[u128]) -> u128 {
    xs.iter().fold(1u128, |p, &x| p.saturating_mul(x))
}

fn to_u64(x: u128) -> u64 {
    u64::try_from(x).unwrap_or(u64::MAX)
}

/// Parameters of an MLP through `sizes` (weights and biases), with a LayerNorm (scale and
/// shift) after each hidden layer when `layer_norm`.
fn mlp_params(sizes: &[u128], layer_norm: bool) -> u128 {
    let mut p = 0u128;
    for w in sizes.windows(2) {
        p = p.saturating_add(mul(&[w[0].saturating_add(1), w[1]]));
    }
    if layer_norm && sizes.len() > 2 {
        for &h in &sizes[1..sizes.len() - 1] {
            p = p.saturating_add(mul(&[2, h]));
        }
    }
    p
}

impl Config {
    /// Replay rows per member: `sac.buffer_size`, capped by what the run can fill
    /// (`run.env_steps + env.num_envs + prefill`), at least `sac.batch_size`; the same as
    /// `train::replay_capacity`.
    pub fn replay_rows(&self, prefill: usize) -> u128 {
        let run = (self.run.env_steps as u128)
            .saturating_add(self.env.num_envs as u128)
            .saturating_add(prefill as u128);
        (self.sac.buffer_size as u128)
            .min(run)
            .max(self.sac.batch_size as u128)
    }

    /// The estimated memory of a run of this config with one learner, in bytes
    /// ([`Config::memory_estimate_for`]`(1).total()`).
    pub fn memory_estimate(&self) -> u64 {
        self.memory_estimate_for(1).total()
    }

    /// The estimated memory of a run of this config with `members` learners trained together
    /// (a batched sweep), by part, in bytes. All floats are 4 bytes; with
    /// K = `members`, N = K · `env.num_envs`, H = Σ `sac.hidden`, B = `sac.batch_size`,
    /// S = `scenario.count`:
    ///
    /// - env = N · ([`ENV_INSTANCE_BYTES`] + 4 · (2·30 + H + 2·6)): each instance's state and
    ///   step, and the actor's activations over it when acting;
    /// - replay = (K · C + P) · 4 · [`REPLAY_ROW_FLOATS`] (68): C = min(`sac.buffer_size`,
    ///   `run.env_steps` + `env.num_envs` + P), at least B, rows per member
    ///   ([`Config::replay_rows`]); P = `psac.random_transitions` for `train.algo = "psac"`
    ///   (the pre-fill, also held on the host); D1's plans are found at run time and left out
    ///   (typically a few thousand rows);
    /// - networks = K · 4 · 5 · (actor + 2 critics): weights, gradients, Adam's m and v and the
    ///   target critics, the actor 30 → `sac.hidden` → 12 and each critic 36 → `sac.hidden` → 1
    ///   (weights and biases, LayerNorm with `sac.critic_layer_norm`);
    /// - minibatch = K · B · 4 · (2 · 68 + [`UPDATE_ACTIVATION_COPIES`] (24) · (36 + H + 12)):
    ///   the sampled rows and the activations and gradients of one update;
    /// - swarms = `pso.population` · S · [`PARTICLE_BYTES`] (140);
    /// - scenarios = S · ([`SCENARIO_BYTES`] + [`WIRE_BYTES`] · wires per scenario), the wires
    ///   `scenario.wires` or `scenario.random.wires_max`.
    ///
    /// A deliberately generous upper bound (parts that live at different times are added; on
    /// `--device gpu` the rings and networks are on the adapter) that stays small for real
    /// runs: the paper config needs about 36 MB. Saturates at `u64::MAX`; never panics.
    pub fn memory_estimate_for(&self, members: usize) -> MemoryEstimate {
        let k = members as u128;
        let a = &self.sac;
        let h = a
            .hidden
            .iter()
            .fold(0u128, |t, &w| t.saturating_add(w as u128));
        let (obs, act) = (OBS as u128, ACT as u128);
        let n = mul(&[k, self.env.num_envs as u128]);
        let per_env = (ENV_INSTANCE_BYTES as u128)
            .saturating_add(mul(&[4, (2 * obs + 2 * act).saturating_add(h)]));
        let prefill = if self.train.algo == Algo::Psac {
            self.psac.random_transitions
        } else {
            0
        };
        let rows = mul(&[k, self.replay_rows(prefill)]).saturating_add(prefill as u128);
        let sizes = |input: u128, output: u128| {
            let mut s = vec![input];
            s.extend(a.hidden.iter().map(|&w| w as u128));
            s.push(output);
            s
        };
        let params = mlp_params(&sizes(obs, 2 * act), false).saturating_add(mul(&[
            2,
            mlp_params(&sizes(obs + act, 1), a.critic_layer_norm),
        ]));
        let widths = (obs + act + 2 * act).saturating_add(h);
        let minibatch_row = (2 * REPLAY_ROW_FLOATS as u128)
            .saturating_add(mul(&[UPDATE_ACTIVATION_COPIES as u128, widths]));
        let s = &self.scenario;
        let wires = match s.distribution {
            Distribution::Fixed => s.wires.len(),
            Distribution::Random => s.random.wires_max,
        } as u128;
        MemoryEstimate {
            env: to_u64(mul(&[n, per_env])),
            replay: to_u64(mul(&[rows, 4, REPLAY_ROW_FLOATS as u128])),
            networks: to_u64(mul(&[k, 4, 5, params])),
            minibatch: to_u64(mul(&[k, a.batch_size as u128, 4, minibatch_row])),
            swarms: to_u64(mul(&[
                self.pso.population as u128,
                s.count as u128,
                PARTICLE_BYTES as u128,
            ])),
            scenarios: to_u64(mul(&[
                s.count as u128,
                (SCENARIO_BYTES as u128).saturating_add(mul(&[WIRE_BYTES as u128, wires])),
            ])),
        }
    }

    /// The message refusing this config with `members` learners when its
    /// [`Config::memory_estimate_for`] is more than `available` (a pure function): it names the
    /// largest part's key and value, the estimate, every part with its bytes, and what the
    /// machine offers.
    pub fn memory_problem(&self, members: usize, available: &Available) -> Option<String> {
        let est = self.memory_estimate_for(members);
        let total = est.total();
        if total <= available.bytes {
            return None;
        }
        let parts = est.parts();
        let named = match parts[0].1 {
            "env.num_envs" => format!("env.num_envs = {}", self.env.num_envs),
            "sac.buffer_size" => format!("sac.buffer_size = {}", self.sac.buffer_size),
            "sac.hidden" => format!("sac.hidden = {:?}", self.sac.hidden),
            "sac.batch_size" => format!("sac.batch_size = {}", self.sac.batch_size),
            "pso.population" => format!(
                "pso.population = {}, scenario.count = {}",
                self.pso.population, self.scenario.count
            ),
            _ => format!("scenario.count = {}", self.scenario.count),
        };
        let list: Vec<String> = parts
            .iter()
            .map(|(part, _, b)| {
                let keys = match *part {
                    "env" => "env.num_envs × sac.hidden",
                    "replay" => "sac.buffer_size, run.env_steps",
                    "networks" => "sac.hidden",
                    "minibatch" => "sac.batch_size × sac.hidden",
                    "swarms" => "pso.population × scenario.count",
                    _ => "scenario.count",
                };
                format!("{part} ({keys}) {}", format_bytes(*b))
            })
            .collect();
        let members = if members > 1 {
            format!(" with {members} learners")
        } else {
            String::new()
        };
        Some(format!(
            "{named}: must be small enough for this machine's memory: the run{members} \
             needs an estimated {} ({}), more than the {} this machine offers ({})",
            format_bytes(total),
            list.join(", "),
            format_bytes(available.bytes),
            available.source
        ))
    }

    /// Refuses (exit 2) this config with `members` learners trained together when its estimate
    /// is more than this machine offers ([`available_memory`]; unknown: accepted).
    /// [`Config::validate`] checks one learner; a batched sweep calls this with its K.
    pub fn check_memory_for(&self, members: usize) -> Result<(), ConfigError> {
        match available_memory().and_then(|a| self.memory_problem(members, &a)) {
            Some(m) => Err(ConfigError::Invalid(vec![m])),
            None => Ok(()),
        }
    }

    /// What [`Config::validate`] checks of one learner, for `members` learners trained
    /// together (a batched sweep): their `members · env.num_envs` instances are indexed in u32,
    /// and the run fits this machine's memory ([`Config::check_memory_for`]).
    pub fn check_members(&self, members: usize) -> Result<(), ConfigError> {
        let n = (members as u128) * (self.env.num_envs as u128);
        if n > u32::MAX as u128 {
            return Err(ConfigError::Invalid(vec![format!(
                "env.num_envs = {}: must be at most {} with {members} learners trained together: \
                 {members} · env.num_envs = {n} instances, more than {} (instances are indexed \
                 in u32 by the env and its kernel)",
                self.env.num_envs,
                u32::MAX as usize / members.max(1),
                u32::MAX
            )]));
        }
        self.check_memory_for(members)
    }
}

fn joints(v: &[f64]) -> [f64; JOINTS] {
    v.try_into().expect("validated: 6 joint values")
}

fn fmt_vec(v: &[f64]) -> String {
    format!("{v:?}")
}

/// Collects "field = value: allowed" messages.
#[derive(Default)]
struct Validator {
    errors: Vec<String>,
}

impl Validator {
    fn fail(&mut self, field: &str, value: impl fmt::Display, allowed: impl fmt::Display) {
        self.errors
            .push(format!("{field} = {value}: must be {allowed}"));
    }

    fn finite(&mut self, field: &str, x: f64) -> bool {
        let ok = x.is_finite();
        if !ok {
            self.fail(field, x, "a finite number");
        }
        ok
    }

    fn non_negative(&mut self, field: &str, x: f64) -> bool {
        let ok = x.is_finite() && x >= 0.0;
        if !ok {
            self.fail(field, x, "a finite number >= 0");
        }
        ok
    }

    fn positive(&mut self, field: &str, x: f64) -> bool {
        let ok = x.is_finite() && x > 0.0;
        if !ok {
            self.fail(field, x, "a finite number > 0");
        }
        ok
    }

    /// A share in [0, 1) of something drawn from D1, which must then stay in the buffer
    /// (`keep_dataset`); returns whether it is fine.
    fn d1_share(&mut self, field: &str, x: f64, keep_dataset: bool) -> bool {
        if !(0.0..1.0).contains(&x) {
            self.fail(field, x, "a share in [0, 1)");
            false
        } else if x > 0.0 && !keep_dataset {
            self.fail(
                field,
                x,
                "0 unless psac.keep_dataset = true (D1 must stay in the buffer)",
            );
            false
        } else {
            true
        }
    }

    /// At most `max` (the range of the type a later cast narrows it to, `why`); returns whether
    /// it is.
    fn at_most(&mut self, field: &str, x: usize, max: u64, why: &str) -> bool {
        let ok = x as u64 <= max;
        if !ok {
            self.fail(field, x, format!("at most {max} ({why})"));
        }
        ok
    }

    fn at_least(&mut self, field: &str, x: usize, min: usize) {
        if x < min {
            self.fail(field, x, format!("at least {min}"));
        }
    }

    /// Six finite values; returns whether it is.
    fn joint_vec(&mut self, field: &str, q: &[f64]) -> bool {
        if q.len() != JOINTS {
            self.fail(
                field,
                fmt_vec(q),
                format!("{JOINTS} values, one per joint (got {})", q.len()),
            );
            return false;
        }
        let mut ok = true;
        for (i, &x) in q.iter().enumerate() {
            ok &= self.finite(&format!("{field}[{i}]"), x);
        }
        ok
    }
}

/// Applies one `section.key[.index...]=value` override to a TOML tree. The value is read as a
/// TOML value (`1.5`, `[1, 2]`, `true`, `"text"`), or as a bare string when it is not one.
pub fn apply_override(table: &mut toml::Table, arg: &str) -> Result<(), ConfigError> {
    let err = |message: String| ConfigError::Override {
        arg: arg.to_string(),
        message,
    };
    let (key, raw) = arg
        .split_once('=')
        .ok_or_else(|| err("expected section.key=value".into()))?;
    let parts: Vec<&str> = key.trim().split('.').collect();
    if parts.len() < 2 || parts.iter().any(|p| p.is_empty()) {
        return Err(err(format!(
            "key `{}` must be section.key (for example scenario.safety_margin)",
            key.trim()
        )));
    }
    let value = parse_value(raw.trim());
    let (last, path) = parts.split_last().expect("at least two parts");
    let mut node = table
        .entry(path[0].to_string())
        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    for part in &path[1..] {
        node = step_into(node, part).map_err(err)?;
    }
    match node {
        toml::Value::Table(t) => {
            t.insert(last.to_string(), value);
        }
        toml::Value::Array(a) => {
            let i: usize = last
                .parse()
                .map_err(|_| err(format!("`{last}` is not an index into an array")))?;
            let len = a.len();
            let slot = a
                .get_mut(i)
                .ok_or_else(|| err(format!("index {i} is past the array's {len} elements")))?;
            *slot = value;
        }
        _ => {
            return Err(err(format!(
                "`{}` is not a table or an array",
                path.join(".")
            )))
        }
    }
    Ok(())
}

fn step_into<'a>(node: &'a mut toml::Value, part: &str) -> Result<&'a mut toml::Value, String> {
    match node {
        toml::Value::Table(t) => Ok(t
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))),
        toml::Value::Array(a) => {
            let i: usize = part
                .parse()
                .map_err(|_| format!("`{part}` is not an index into an array"))?;
            let len = a.len();
            a.get_mut(i).ok_or_else(|| {
                format!("index {i} is past the array's {len} elements (set the whole array)")
            })
        }
        _ => Err(format!(
            "`{part}` is inside a value that is not a table or an array"
        )),
    }
}

fn parse_value(raw: &str) -> toml::Value {
    format!("v = {raw}")
        .parse::<toml::Table>()
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(raw.to_string()))
}

/// Merges `over` into `base`: tables merge key by key, everything else is replaced.
fn merge(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}
