//! The layouts `shaders/env.wgsl` reads and writes (checked field by field against the
//! shader in kernels-tests/tests/layout.rs), and the one function that fills its parameters.

use crate::env::{EnvSetup, Outcome};
use crate::kernels::{GpuDhRow, GpuWire};
use crate::model::{JOINTS, MARGIN_GRADIENT, OBS, WIRE_VECTORS};
use bytemuck::{Pod, Zeroable};

fn pad8(v: &[f64; JOINTS]) -> [f32; 8] {
    std::array::from_fn(|j| if j < JOINTS { v[j] as f32 } else { 0.0 })
}

/// `EnvParams` of shaders/env.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct GpuEnvParams {
    /// DH table.
    pub dh: [GpuDhRow; JOINTS],
    /// Lower joint limits (6 of 8 used).
    pub q_min: [f32; 8],
    /// Upper joint limits.
    pub q_max: [f32; 8],
    /// Instances.
    pub n: u32,
    /// Episode limit.
    pub max_steps: u32,
    /// Scenarios (`EnvSetup::scenarios`).
    pub scenario_count: u32,
    /// `EnvSetup::scenario_stride`: how far an instance moves on after an episode (0: not).
    pub scenario_stride: u32,
    /// α_s.
    pub step_size: f32,
    /// Action clip.
    pub action_limit: f32,
    /// ε.
    pub success_tolerance: f32,
    /// Observation cap of distances.
    pub distance_cap: f32,
    /// R_suc.
    pub reward_success: f32,
    /// R_out.
    pub reward_out_of_range: f32,
    /// R_ob.
    pub reward_collision: f32,
    /// r⁻.
    pub reward_no_progress: f32,
    /// Guidance gain.
    pub guide_gain: f32,
    /// Guidance clip, low.
    pub guide_clip_min: f32,
    /// Guidance clip, high.
    pub guide_clip_max: f32,
    /// Values per observation (`EnvSetup::obs_width`: 30, 48 extended or 54 gradient).
    pub obs_width: u32,
    /// p of the proximity cost (0 = none).
    pub proximity_penalty: f32,
    /// c of the proximity cost (cm).
    pub proximity_range: f32,
    /// The safety shield's margin (cm; 0 = off).
    pub shield_margin: f32,
    /// 1: the shield over every pair and along the step (`env.shield = "all"`), 0: the
    /// tightest pair's.
    pub shield_all: u32,
    /// The shield's penalty per unit of action it changed (0 = none).
    pub shield_penalty: f32,
    /// Padding.
    pub _pad1: u32,
    /// Padding.
    pub _pad2: u32,
    /// Padding.
    pub _pad3: u32,
}

/// `EnvScenario` of shaders/env.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct GpuEnvScenario {
    /// q_s.
    pub start: [f32; JOINTS],
    /// q_g.
    pub goal: [f32; JOINTS],
    /// Capped per-link distances at q_s (float64 on the host).
    pub start_distance: [f32; JOINTS],
    /// The extended observation's capped wire vectors at q_s (float64 on the host; zero with
    /// the paper's observation).
    pub start_vectors: [f32; WIRE_VECTORS],
    /// The gradient observation's margin gradient at q_s (float64 on the host; zero with the
    /// others).
    pub start_gradient: [f32; MARGIN_GRADIENT],
    /// First wire.
    pub wire_offset: u32,
    /// Wires.
    pub wire_count: u32,
}

/// `EpisodeState` of shaders/env.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct GpuEpisodeState {
    /// Steps so far.
    pub steps: u32,
    /// Return so far.
    pub ret: f32,
}

/// `StepOut` of shaders/env.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct GpuStepOut {
    /// Reward.
    pub reward: f32,
    /// `RewardKind::code`.
    pub kind: u32,
    /// 1 when terminated.
    pub terminated: u32,
    /// 1 when truncated.
    pub truncated: u32,
    /// The episode's return including this step.
    pub episode_return: f32,
    /// The episode's length including this step.
    pub episode_length: u32,
    /// 1.0 when terminated, else 0.0.
    pub terminal: f32,
    /// [`Outcome::ONGOING_CODE`] while the episode goes on, else [`Outcome::code`].
    pub outcome: f32,
}

impl GpuStepOut {
    /// 32-bit words of one `StepOut`: the columns of the step-out buffer seen as `[N, WORDS]`.
    pub const WORDS: usize = std::mem::size_of::<GpuStepOut>() / 4;
    /// Column of `reward`.
    pub const REWARD: usize = std::mem::offset_of!(GpuStepOut, reward) / 4;
    /// Column of `episode_return`.
    pub const EPISODE_RETURN: usize = std::mem::offset_of!(GpuStepOut, episode_return) / 4;
    /// Column of `terminal`.
    pub const TERMINAL: usize = std::mem::offset_of!(GpuStepOut, terminal) / 4;
    /// Column of `outcome`.
    pub const OUTCOME: usize = std::mem::offset_of!(GpuStepOut, outcome) / 4;

    /// How the episode ended at this step, if it did.
    pub fn ended(&self) -> Option<Outcome> {
        Outcome::ALL.into_iter().find(|o| o.code() == self.outcome)
    }
}

impl GpuEnvParams {
    /// The kernel's parameters for `setup`: the one place the reward's and the env's
    /// constants meet the shader's layout.
    pub fn of(setup: &EnvSetup) -> GpuEnvParams {
        let r = &setup.reward;
        let n = setup.num_envs();
        let width = setup.obs_width();
        GpuEnvParams {
            dh: GpuDhRow::table(&r.robot),
            q_min: pad8(&r.q_min),
            q_max: pad8(&r.q_max),
            n: n as u32,
            max_steps: setup.max_steps,
            scenario_count: setup.scenarios.len() as u32,
            scenario_stride: setup.scenario_stride,
            step_size: setup.step_size as f32,
            action_limit: setup.action_limit as f32,
            success_tolerance: r.success_tolerance as f32,
            distance_cap: setup.distance_cap as f32,
            reward_success: r.terms.reward_success as f32,
            reward_out_of_range: r.terms.reward_out_of_range as f32,
            reward_collision: r.terms.reward_collision as f32,
            reward_no_progress: r.terms.reward_no_progress as f32,
            guide_gain: r.terms.guide_gain as f32,
            guide_clip_min: r.terms.guide_clip_min as f32,
            guide_clip_max: r.terms.guide_clip_max as f32,
            obs_width: width as u32,
            proximity_penalty: r.terms.proximity_penalty as f32,
            proximity_range: r.terms.proximity_range as f32,
            shield_margin: setup.shield_margin as f32,
            shield_all: u32::from(setup.shield == crate::config::Shield::All),
            shield_penalty: r.terms.shield_penalty as f32,
            _pad1: 0,
            _pad2: 0,
            _pad3: 0,
        }
    }
}

/// The scenarios as the kernel reads them, and their wires end to end.
pub fn scenarios_of(setup: &EnvSetup) -> (Vec<GpuEnvScenario>, Vec<GpuWire>) {
    let r = &setup.reward;
    let mut wires = Vec::new();
    let scenarios: Vec<GpuEnvScenario> = setup
        .scenarios
        .iter()
        .map(|s| {
            let offset = wires.len() as u32;
            wires.extend(
                s.wires
                    .iter()
                    .map(|w| GpuWire::new(w, r.link_radius, r.safety_margin)),
            );
            // The twin's first observation gives the start's distances and (extended) vectors
            // and (gradient) margin gradient; those it does not observe are 0.
            let first = setup.reset_obs(s);
            let value = |k: usize| first.get(k).map_or(0.0, |&x| x as f32);
            GpuEnvScenario {
                start: s.start.map(|x| x as f32),
                goal: s.goal.map(|x| x as f32),
                start_distance: std::array::from_fn(|j| value(3 * JOINTS + j)),
                start_vectors: std::array::from_fn(|k| value(OBS + k)),
                start_gradient: std::array::from_fn(|j| value(OBS + WIRE_VECTORS + j)),
                wire_offset: offset,
                wire_count: s.wires.len() as u32,
            }
        })
        .collect();
    (scenarios, wires)
}
