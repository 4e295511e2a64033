//! The environment step for 16 instances at once, in float32: the lane twin of
//! [`crate::env::cpu::CpuEnv`] (float64) and of `shaders/env.wgsl`.
//!
//! State, structure of arrays in blocks of 16 instances: each block's observation, field by
//! field (30 values, 48 extended), and its instances' wires (position, direction, 1/length²,
//! threshold; instances with fewer wires than the most in any scenario carry padding wires
//! that never come near). A step computes for the block: the clipped action's move, the
//! kinematics, every link against every wire (distance, margin, nearest wire, collision),
//! the reward (success, range, collision, the region-guided `R_o` with its no-progress term
//! and the proximity cost) and the next observation; then, lane by lane where an episode
//! ended, the truncation, the episode record and the same-step reset to the next scenario's
//! start. It writes the step's results into a [`StepBatch`] the caller keeps, so a loop of
//! steps allocates nothing after the first.
//!
//! The safety shield and the gradient observation stay on the float64 env (they differ from
//! the paper's env and are not here): [`SimdEnv::new`] says so.

// Lane loops index several arrays by the lane on purpose: that is what vectorises.
#![allow(clippy::needless_range_loop)]

mod step;
mod vec_env;

use step::{Chunk, Consts, Ctx};

use crate::env::{EnvSetup, EnvState, Episode, Outcome, Rows, StepBatch, VecEnv};
use crate::error::InputError;
use crate::model::{Observation, RewardKind, JOINTS, OBS};
use crate::simd::fk::{points, DhLanes};
use crate::simd::geometry::{inv_or_zero, point_distance2, segment_distance2};
use crate::simd::lanes::{F, LANES, M};
use crate::simd::{dispatch, Isa};
use rayon::prelude::*;

/// Floats per wire: position (3), direction (3), 1/|direction|², threshold.
const WIRE_FIELDS: usize = 8;

/// Blocks per rayon task.
const CHUNK: usize = 8;

/// Environment instances on the vectorised CPU engine, state in float32.
pub struct SimdEnv {
    setup: EnvSetup,
    isa: Isa,
    dh: DhLanes,
    consts: Consts,
    width: usize,
    wires_max: usize,
    /// Per block: `width` fields of 16 lanes.
    obs: Vec<F>,
    /// Per block: `wires_max × WIRE_FIELDS` fields.
    wires: Vec<F>,
    /// Per instance (padded to whole blocks).
    inst: Vec<Inst>,
    /// Each scenario's wires, as the blocks carry them.
    scenario_wires: Vec<Vec<[f32; WIRE_FIELDS]>>,
    /// Each scenario's first observation (when there is no start noise).
    reset_obs: Vec<Vec<f32>>,
    n: usize,
}

/// One instance's bookkeeping.
#[derive(Debug, Clone, Copy, Default)]
struct Inst {
    steps: u32,
    ret: f32,
    episode: u64,
    scenario: u32,
}

/// A padding wire: far away, never touching (threshold −∞), never nearest.
const PAD_WIRE: [f32; WIRE_FIELDS] = [1e18, 1e18, 1e18, 0.0, 0.0, 0.0, 0.0, f32::NEG_INFINITY];

impl SimdEnv {
    /// All instances at their scenario's start, on the best instruction set of this CPU.
    pub fn new(setup: EnvSetup) -> Result<SimdEnv, InputError> {
        SimdEnv::on(setup, Isa::detect())
    }

    /// The same on instruction set `isa`.
    pub fn on(setup: EnvSetup, isa: Isa) -> Result<SimdEnv, InputError> {
        if setup.shield_margin > 0.0 {
            return Err(InputError::about(
                "env.shield_margin",
                "the vectorised CPU env has no safety shield; use env.cpu_engine = \"f64\"",
            ));
        }
        if setup.observation == Observation::Gradient {
            return Err(InputError::about(
                "env.observation",
                "the vectorised CPU env observes \"paper\" or \"extended\"; \"gradient\" needs \
                 env.cpu_engine = \"f64\"",
            ));
        }
        let r = &setup.reward;
        let dh = DhLanes::new(&r.robot);
        let consts = Consts::new(&setup, &dh);
        let scenario_wires: Vec<Vec<[f32; WIRE_FIELDS]>> = setup
            .scenarios
            .iter()
            .map(|s| {
                s.wires
                    .iter()
                    .map(|w| {
                        let d: [f64; 3] = std::array::from_fn(|c| w.to[c] - w.from[c]);
                        let e = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                        let t = r.link_radius + w.radius + r.safety_margin;
                        [
                            w.from[0] as f32,
                            w.from[1] as f32,
                            w.from[2] as f32,
                            d[0] as f32,
                            d[1] as f32,
                            d[2] as f32,
                            inv_or_zero(e as f32),
                            t as f32,
                        ]
                    })
                    .collect()
            })
            .collect();
        // At least one wire (a padding one where a scenario has none), so that every block has
        // its slice of wires.
        let wires_max = scenario_wires
            .iter()
            .map(Vec::len)
            .max()
            .unwrap_or(0)
            .max(1);
        let reset_obs = setup
            .scenarios
            .iter()
            .map(|s| setup.reset_obs(s).iter().map(|&x| x as f32).collect())
            .collect();
        let n = setup.num_envs();
        let blocks = n.div_ceil(LANES);
        let width = setup.obs_width();
        let mut env = SimdEnv {
            isa,
            dh,
            consts,
            width,
            wires_max,
            obs: vec![F::zero(); blocks * width],
            wires: vec![F::zero(); blocks * wires_max * WIRE_FIELDS],
            inst: vec![Inst::default(); blocks * LANES],
            scenario_wires,
            reset_obs,
            n,
            setup,
        };
        env.reset();
        Ok(env)
    }

    /// The instruction set it runs on.
    pub fn isa(&self) -> Isa {
        self.isa
    }

    /// Counted FLOPs of one instance's step ([`crate::simd::flops::env`]), with the most wires of
    /// any scenario.
    pub fn flops(&self) -> f64 {
        let links = self.consts.links.iter().filter(|l| !l.1).count();
        crate::simd::flops::env(&self.dh, links, self.wires_max)
    }

    /// Puts instance `i` (lane `l` of block `b`) at the start of episode `episode` of
    /// `scenario`.
    fn start_episode(&mut self, i: usize, scenario: u32, episode: u64) {
        let obs = start_obs(&self.setup, &self.reset_obs, i, scenario, episode);
        set_lane(&mut self.obs, self.width, i, &obs);
        let wires = &self.scenario_wires[scenario as usize];
        set_wires(&mut self.wires, self.wires_max, i, wires);
        self.inst[i] = Inst {
            steps: 0,
            ret: 0.0,
            episode,
            scenario,
        };
    }

    /// One step of every instance into `out` (its vectors resized on the first call, reused
    /// after).
    pub fn step_into(&mut self, actions: &[[f32; JOINTS]], out: &mut StepBatch) {
        assert_eq!(actions.len(), self.n, "one action per instance");
        let (n, w) = (self.n, self.width);
        prepare(out, n, w);
        let ww = self.wires_max * WIRE_FIELDS;
        let per = CHUNK * LANES;
        let ctx = Ctx {
            dh: &self.dh,
            c: &self.consts,
            setup: &self.setup,
            reset_obs: &self.reset_obs,
            scenario_wires: &self.scenario_wires,
            width: w,
            wires_max: self.wires_max,
            isa: self.isa,
        };
        let next_obs = out_rows(&mut out.next_obs);
        let obs_out = out_rows(&mut out.obs);
        let state = self
            .obs
            .par_chunks_mut(CHUNK * w)
            .zip(self.wires.par_chunks_mut(CHUNK * ww))
            .zip(self.inst.par_chunks_mut(per))
            .zip(actions.par_chunks(per));
        let rows = next_obs
            .par_chunks_mut(per * w)
            .zip(obs_out.par_chunks_mut(per * w));
        let flags = out
            .reward
            .par_chunks_mut(per)
            .zip(out.kind.par_chunks_mut(per))
            .zip(out.terminated.par_chunks_mut(per))
            .zip(out.truncated.par_chunks_mut(per))
            .zip(out.episode.par_chunks_mut(per));
        state
            .zip(rows)
            .zip(flags)
            .enumerate()
            .for_each(|(c, ((state, rows), flags))| {
                let (((obs, wires), inst), actions) = state;
                let (next_obs, obs_out) = rows;
                let ((((reward, kind), terminated), truncated), episode) = flags;
                ctx.run(Chunk {
                    first: c * per,
                    obs,
                    wires,
                    inst,
                    actions,
                    next_obs,
                    obs_out,
                    reward,
                    kind,
                    terminated,
                    truncated,
                    episode,
                });
            });
    }
}

/// The observation that episode `episode` of instance `i` starts from on `scenario` (the
/// scenario's cached one without start noise).
fn start_obs<'a>(
    setup: &EnvSetup,
    cached: &'a [Vec<f32>],
    i: usize,
    scenario: u32,
    episode: u64,
) -> std::borrow::Cow<'a, [f32]> {
    if setup.start_noise == 0.0 {
        std::borrow::Cow::Borrowed(&cached[scenario as usize])
    } else {
        let obs = setup.reset_obs_of(i, scenario, episode);
        std::borrow::Cow::Owned(obs.iter().map(|&x| x as f32).collect())
    }
}

/// Writes instance `i`'s observation into the blocks.
fn set_lane(obs: &mut [F], width: usize, i: usize, values: &[f32]) {
    let (b, l) = (i / LANES, i % LANES);
    for (f, &v) in values.iter().enumerate() {
        obs[b * width + f].0[l] = v;
    }
}

/// Writes instance `i`'s wires into the blocks (padding after the scenario's own).
fn set_wires(blocks: &mut [F], wires_max: usize, i: usize, wires: &[[f32; WIRE_FIELDS]]) {
    let (b, l) = (i / LANES, i % LANES);
    let base = b * wires_max * WIRE_FIELDS;
    for k in 0..wires_max {
        let w = wires.get(k).unwrap_or(&PAD_WIRE);
        for (f, &v) in w.iter().enumerate() {
            blocks[base + k * WIRE_FIELDS + f].0[l] = v;
        }
    }
}

/// The output's vectors at `n` instances of width `w`.
fn prepare(out: &mut StepBatch, n: usize, w: usize) {
    if out.reward.len() != n || out.next_obs.width() != w || out.next_obs.len() != n {
        *out = StepBatch {
            next_obs: Rows::filled(n, w, 0.0),
            obs: Rows::filled(n, w, 0.0),
            reward: vec![0.0; n],
            kind: vec![RewardKind::None; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            episode: vec![None; n],
        };
    }
}

fn out_rows(rows: &mut Rows<f32>) -> &mut [f32] {
    rows.as_flat_mut()
}
