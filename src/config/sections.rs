//! The config's sections, one TOML section per struct, and their defaults (the paper scenario).

use crate::model::{DhRow, Robot, JOINTS};
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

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
    /// Which shield (with `shield_margin` > 0): `"tightest"`, the tightest pair's first-order
    /// margin at the step's end (above), or `"all"`, every link–wire pair projected in turn,
    /// then the step halved while the true clearance at its middle or end touches a wire (no
    /// effect while `shield_margin` = 0)
    /// ([`crate::model::shield_all`]; the device env's kernel too, not the vectorised CPU
    /// engine, which has no shield).
    pub shield: Shield,
    /// The training env on the CPU (`--device cpu`): `"f64"`, the float64 model instance by
    /// instance (the reference, bit-exact with the committed golden outputs), or `"simd"`,
    /// the vectorised float32 engine (`crate::env::simd`, 16 instances per instruction; no
    /// shield, no gradient observation). The learner, not the env, bounds training on the
    /// CPU, so the default is the reference; sweeps over thousands of instances gain from
    /// `"simd"`.
    pub cpu_engine: CpuEngine,
}

/// `env.shield`: which safety shield steps pass through.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Shield {
    /// The tightest pair's first-order margin at the step's end.
    #[default]
    Tightest,
    /// Every pair, and the true clearance along the step.
    All,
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
            shield: Shield::Tightest,
            cpu_engine: CpuEngine::F64,
        }
    }
}
