//! Region-guided reward and termination of one environment step (SPEC §5, eqs. 13–18).
//!
//! Conventions: a pure function of the previous configuration `q_l`, the current `q`, the goal
//! `q_g` and the scenario's wires. Checked in this order: success `‖q − q_g‖₂ < ε` → `R_suc`;
//! out of range, any `q^i ≤ q_min^i` or `q^i ≥ q_max^i` (the strict limits `−2π < q < 2π` by
//! default) → `R_out`; collision `f_ob(q) = 0` → `R_ob`; each of these terminates. Otherwise
//! `R_o = r_q + [r_q ≤ 0]·r⁻` with `r_q = Σ_i α_1^i ((q_l^i − q_g^i)² − (q^i − q_g^i)²)` and
//! `α_1^i = k / clip(|q^i − q_g^i| / π, c_lo, c_hi)` (k = 5, c = [0.08, 1] by default).
//! Beyond the paper (`reward.proximity_penalty` p > 0): an ordinary step also pays
//! `p · (1 − clip(m / c, 0, 1))`, m the smallest link margin at `q` (distance − threshold) and
//! c = `reward.proximity_range`: a dense signal of how near the wires the arm is, which the
//! collision's sparse `R_ob` alone does not give. 0 by default (the paper's reward).
//! The time limit is the environment's business (a truncation, never a terminal).

use super::{link_clearance, Robot, Wire, JOINTS};
use std::f64::consts::PI;

/// `[reward]`: the terms of the region-guided reward (SPEC §5; the defaults are the paper's).
/// The config section deserialises straight into this type, and the kernels' parameters are
/// made from it (`env::gpu::GpuEnvParams::of`, the vectorised engine's constants): a new term
/// is a field here with its default and [`RewardTerms::rules`] entry, its use in [`step_reward`],
/// and its twins in the vectorised engine and `shaders/env.wgsl`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RewardTerms {
    /// R_suc, on reaching the goal.
    pub reward_success: f64,
    /// R_out, on leaving the joint range.
    pub reward_out_of_range: f64,
    /// R_ob, on a collision.
    pub reward_collision: f64,
    /// r⁻, added to r_q when a step makes no progress (r_q ≤ 0).
    pub reward_no_progress: f64,
    /// The gain k in α_1 = k / clip(|q − q_g|/π, lo, hi).
    pub guide_gain: f64,
    /// The clip's lower bound lo.
    pub guide_clip_min: f64,
    /// The clip's upper bound hi.
    pub guide_clip_max: f64,
    /// Beyond the paper: an ordinary step pays `proximity_penalty · (1 − clip(m /
    /// proximity_range, 0, 1))`, m its smallest link margin (cm beyond r_L + r_O + r_safe);
    /// 0 = none (the paper's reward).
    pub proximity_penalty: f64,
    /// The margin (cm) beyond which the proximity cost is 0.
    pub proximity_range: f64,
    /// Beyond the paper: with the safety shield on (`env.shield_margin` > 0), an ordinary step
    /// the shield moved pays `shield_penalty · |Δa|`, Δa the change it made to the action (the
    /// step's change over α_s, per joint; Euclidean): the shield's corrections as a training
    /// signal, so that the policy learns the steps it would not need corrected. 0 = none; no
    /// effect while the shield is off.
    pub shield_penalty: f64,
}

impl Default for RewardTerms {
    fn default() -> Self {
        RewardTerms {
            reward_success: 200.0,
            reward_out_of_range: -100.0,
            reward_collision: -100.0,
            reward_no_progress: -1.0,
            guide_gain: 5.0,
            guide_clip_min: 0.08,
            guide_clip_max: 1.0,
            proximity_penalty: 0.0,
            proximity_range: 5.0,
            shield_penalty: 0.0,
        }
    }
}

/// What a reward term must be; the config's validation checks it and names the key.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rule {
    /// Any finite number.
    Finite,
    /// A finite number > 0.
    Positive,
    /// A finite number >= 0.
    NonNegative,
}

impl RewardTerms {
    /// Every term, by its key in `[reward]`, with its value and rule (`guide_clip_min` must
    /// also be at most `guide_clip_max`).
    pub fn rules(&self) -> [(&'static str, f64, Rule); 10] {
        [
            ("reward_success", self.reward_success, Rule::Finite),
            (
                "reward_out_of_range",
                self.reward_out_of_range,
                Rule::Finite,
            ),
            ("reward_collision", self.reward_collision, Rule::Finite),
            ("reward_no_progress", self.reward_no_progress, Rule::Finite),
            ("guide_gain", self.guide_gain, Rule::Positive),
            ("guide_clip_min", self.guide_clip_min, Rule::Positive),
            ("guide_clip_max", self.guide_clip_max, Rule::Positive),
            (
                "proximity_penalty",
                self.proximity_penalty,
                Rule::NonNegative,
            ),
            ("proximity_range", self.proximity_range, Rule::Positive),
            ("shield_penalty", self.shield_penalty, Rule::NonNegative),
        ]
    }
}

/// Reward constants and limits (SPEC §5 \[choice\] values are the config defaults).
#[derive(Debug, Clone, PartialEq)]
pub struct RewardParams {
    /// The arm.
    pub robot: Robot,
    /// Lower joint limits q_min (rad, exclusive).
    pub q_min: [f64; JOINTS],
    /// Upper joint limits q_max (rad, exclusive).
    pub q_max: [f64; JOINTS],
    /// Link capsule radius r_L (cm).
    pub link_radius: f64,
    /// Safety margin r_safe (cm).
    pub safety_margin: f64,
    /// Success tolerance ε on ‖q − q_g‖₂ (rad).
    pub success_tolerance: f64,
    /// The reward's terms (the config's `[reward]`).
    pub terms: RewardTerms,
}

/// Which branch of the reward fired.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RewardKind {
    /// Reached the goal.
    Success,
    /// Left the joint range.
    OutOfRange,
    /// A link touches a wire.
    Collision,
    /// An ordinary step.
    None,
}

impl RewardKind {
    /// The code the env kernel writes (`KIND_*` in the shaders).
    pub const fn code(self) -> u32 {
        match self {
            RewardKind::None => 0,
            RewardKind::Success => 1,
            RewardKind::OutOfRange => 2,
            RewardKind::Collision => 3,
        }
    }

    /// The kind of a kernel code, if it is one.
    pub fn from_code(code: u32) -> Option<RewardKind> {
        [
            RewardKind::None,
            RewardKind::Success,
            RewardKind::OutOfRange,
            RewardKind::Collision,
        ]
        .into_iter()
        .find(|k| k.code() == code)
    }

    /// The name used in JSON and reports.
    pub fn as_str(self) -> &'static str {
        match self {
            RewardKind::Success => "success",
            RewardKind::OutOfRange => "out_of_range",
            RewardKind::Collision => "collision",
            RewardKind::None => "none",
        }
    }
}

/// The result of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutcome {
    /// The reward.
    pub reward: f64,
    /// The branch that produced it.
    pub kind: RewardKind,
    /// True for success, out of range and collision.
    pub terminated: bool,
    /// `d^i` at `q`: per-link distance to the nearest wire (cm; +∞ with no wires).
    pub distance: [f64; JOINTS],
}

/// The proximity cost of an ordinary step whose smallest link margin is `margin` (cm; +∞ with
/// no wires): `p · (1 − clip(margin / c, 0, 1))`, 0 when `reward.proximity_penalty` is 0.
pub fn proximity_cost(p: &RewardParams, margin: f64) -> f64 {
    if p.terms.proximity_penalty > 0.0 {
        p.terms.proximity_penalty * (1.0 - (margin / p.terms.proximity_range).clamp(0.0, 1.0))
    } else {
        0.0
    }
}

/// Reward and termination of the step `q_l → q` towards `q_g` among `wires`.
pub fn step_reward(
    p: &RewardParams,
    q_l: &[f64; JOINTS],
    q: &[f64; JOINTS],
    q_g: &[f64; JOINTS],
    wires: &[Wire],
) -> StepOutcome {
    let points = p.robot.joint_points(q);
    let c = link_clearance(&points, wires, p.link_radius, p.safety_margin);
    let goal_error = q
        .iter()
        .zip(q_g)
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f64>()
        .sqrt();
    let out_of_range = (0..JOINTS).any(|i| q[i] <= p.q_min[i] || q[i] >= p.q_max[i]);
    let (reward, kind) = if goal_error < p.success_tolerance {
        (p.terms.reward_success, RewardKind::Success)
    } else if out_of_range {
        (p.terms.reward_out_of_range, RewardKind::OutOfRange)
    } else if c.f_ob == 0 {
        (p.terms.reward_collision, RewardKind::Collision)
    } else {
        // r_q = Σ α_1^i ((q_l − q_g)² − (q − q_g)²): positive when the step closes in.
        let r_q: f64 = (0..JOINTS)
            .map(|i| {
                let err = q[i] - q_g[i];
                let err_l = q_l[i] - q_g[i];
                // α_1 grows as the joint nears its goal (Coulomb-like), clipped to [0.08, 1].
                let alpha = p.terms.guide_gain
                    / (err.abs() / PI).clamp(p.terms.guide_clip_min, p.terms.guide_clip_max);
                alpha * (err_l * err_l - err * err)
            })
            .sum();
        // R_o = r_q + [r_q ≤ 0] r⁻.
        let r = if r_q <= 0.0 {
            r_q + p.terms.reward_no_progress
        } else {
            r_q
        };
        (r - proximity_cost(p, c.min_margin()), RewardKind::None)
    };
    StepOutcome {
        reward,
        kind,
        terminated: kind != RewardKind::None,
        distance: c.distance,
    }
}

/// How an episode ends: the one name for it in reports, statistics and the env kernel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Reached the goal.
    Success,
    /// A link touched a wire.
    Collision,
    /// Left the joint range.
    OutOfRange,
    /// Hit the time limit (`env.max_episode_steps`) without any of the above.
    Timeout,
}

impl Outcome {
    /// Every outcome, in the order of their codes.
    pub const ALL: [Outcome; 4] = [
        Outcome::Success,
        Outcome::Collision,
        Outcome::OutOfRange,
        Outcome::Timeout,
    ];

    /// `StepOut::outcome` while the episode goes on (`OUTCOME_NONE` in the shaders).
    pub const ONGOING_CODE: f32 = 0.0;

    /// The code the env kernel writes into `StepOut::outcome` when the episode ends
    /// (`OUTCOME_*` in the shaders).
    pub const fn code(self) -> f32 {
        match self {
            Outcome::Success => 1.0,
            Outcome::Collision => 2.0,
            Outcome::OutOfRange => 3.0,
            Outcome::Timeout => 4.0,
        }
    }

    /// The outcome of an episode whose last step took reward branch `kind` (an ordinary step
    /// ends an episode only at the time limit).
    pub fn of_last_step(kind: RewardKind) -> Outcome {
        match kind {
            RewardKind::Success => Outcome::Success,
            RewardKind::Collision => Outcome::Collision,
            RewardKind::OutOfRange => Outcome::OutOfRange,
            RewardKind::None => Outcome::Timeout,
        }
    }

    /// Its name in reports: `success`, `collision`, `out_of_range`, `timeout`.
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Success => "success",
            Outcome::Collision => "collision",
            Outcome::OutOfRange => "out_of_range",
            Outcome::Timeout => "timeout",
        }
    }
}

impl std::fmt::Display for Outcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn proximity_cost_falls_linearly_to_zero_at_its_range() {
        let mut p = crate::config::Config::default().reward_params();
        assert_eq!(proximity_cost(&p, 0.0), 0.0, "off by default");
        p.terms.proximity_penalty = 2.0;
        p.terms.proximity_range = 4.0;
        for (m, want) in [
            (-1.0, 2.0),
            (0.0, 2.0),
            (1.0, 1.5),
            (3.0, 0.5),
            (4.0, 0.0),
            (9.0, 0.0),
        ] {
            assert!((proximity_cost(&p, m) - want).abs() < 1e-12, "margin {m}");
        }
        assert_eq!(proximity_cost(&p, f64::INFINITY), 0.0, "no wires, no cost");
    }
}
