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

mod vec_env;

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

/// What the lanes need besides the state.
#[derive(Debug, Clone)]
struct Consts {
    step_size: f32,
    action_limit: f32,
    cap: f32,
    success_tolerance: f32,
    q_min: [f32; JOINTS],
    q_max: [f32; JOINTS],
    reward_success: f32,
    reward_out: f32,
    reward_collision: f32,
    reward_no_progress: f32,
    /// k π, lo π and hi π of α₁.
    guide_gain_pi: f32,
    clip_min_pi: f32,
    clip_max_pi: f32,
    proximity_penalty: f32,
    proximity_range: f32,
    extended: bool,
    /// Per link: 1/|link|², and whether it is the same point as the link before it.
    links: [(f32, bool); JOINTS],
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
        let links = std::array::from_fn(|i| {
            let row = r.robot.dh[i];
            let same = i > 0 && !dh.row_moves(i) && !dh.row_moves(i - 1);
            (inv_or_zero((row.a * row.a + row.d * row.d) as f32), same)
        });
        let consts = Consts {
            step_size: setup.step_size as f32,
            action_limit: setup.action_limit as f32,
            cap: setup.distance_cap as f32,
            success_tolerance: r.success_tolerance as f32,
            q_min: r.q_min.map(|x| x as f32),
            q_max: r.q_max.map(|x| x as f32),
            reward_success: r.reward_success as f32,
            reward_out: r.reward_out_of_range as f32,
            reward_collision: r.reward_collision as f32,
            reward_no_progress: r.reward_no_progress as f32,
            guide_gain_pi: (r.guide_gain * std::f64::consts::PI) as f32,
            clip_min_pi: (r.guide_clip_min * std::f64::consts::PI) as f32,
            clip_max_pi: (r.guide_clip_max * std::f64::consts::PI) as f32,
            proximity_penalty: r.proximity_penalty as f32,
            proximity_range: r.proximity_range as f32,
            extended: setup.observation.has_wire_vectors(),
            links,
        };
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

/// Everything a chunk of blocks reads.
struct Ctx<'a> {
    dh: &'a DhLanes,
    c: &'a Consts,
    setup: &'a EnvSetup,
    reset_obs: &'a [Vec<f32>],
    scenario_wires: &'a [Vec<[f32; WIRE_FIELDS]>],
    width: usize,
    wires_max: usize,
    isa: Isa,
}

/// A chunk of blocks and their slices of the step's output.
struct Chunk<'a> {
    first: usize,
    obs: &'a mut [F],
    wires: &'a mut [F],
    inst: &'a mut [Inst],
    actions: &'a [[f32; JOINTS]],
    next_obs: &'a mut [f32],
    obs_out: &'a mut [f32],
    reward: &'a mut [f32],
    kind: &'a mut [RewardKind],
    terminated: &'a mut [bool],
    truncated: &'a mut [bool],
    episode: &'a mut [Option<Episode>],
}

/// One block's step results per lane, before the episode bookkeeping.
struct Lanes {
    reward: F,
    kind: [u8; LANES],
}

impl Ctx<'_> {
    fn run(&self, ch: Chunk<'_>) {
        let w = self.width;
        let ww = self.wires_max * WIRE_FIELDS;
        let items = ch.actions.len();
        let blocks = items.div_ceil(LANES);
        for b in 0..blocks {
            let lanes = (items - b * LANES).min(LANES);
            let obs = &mut ch.obs[b * w..(b + 1) * w];
            let wires = &ch.wires[b * ww..(b + 1) * ww];
            let acts = &ch.actions[b * LANES..b * LANES + lanes];
            let res = dispatch!(self.isa, (dh: &DhLanes = self.dh, c: &Consts = self.c, obs: &mut [F] = obs,
                                           wires: &[F] = wires, acts: &[[f32; JOINTS]] = acts) -> Lanes {
                step_block(dh, c, obs, wires, acts)
            });
            // The true next observations, row by row, and the same as what the agent sees
            // next where the episode goes on.
            let rows = b * LANES * w..(b * LANES + lanes) * w;
            let next = &mut ch.next_obs[rows.clone()];
            crate::simd::lanes::transpose_rows(self.isa, obs, next, lanes);
            ch.obs_out[rows].copy_from_slice(next);
            for l in 0..lanes {
                let j = b * LANES + l;
                let kind = match res.kind[l] {
                    1 => RewardKind::Success,
                    2 => RewardKind::OutOfRange,
                    3 => RewardKind::Collision,
                    _ => RewardKind::None,
                };
                let reward = res.reward.0[l];
                let terminated = kind != RewardKind::None;
                let inst = &mut ch.inst[j];
                let steps = inst.steps + 1;
                let ret = inst.ret + reward;
                let truncated = !terminated && steps >= self.setup.max_steps;
                let done = terminated || truncated;
                ch.reward[j] = reward;
                ch.kind[j] = kind;
                ch.terminated[j] = terminated;
                ch.truncated[j] = truncated;
                ch.episode[j] = done.then_some(Episode {
                    ret,
                    length: steps,
                    outcome: Outcome::of_last_step(kind),
                });
                if done {
                    let row = (b * LANES + l) * w..(b * LANES + l + 1) * w;
                    let i = ch.first + j;
                    let scenario = self.setup.next_scenario(inst.scenario);
                    let episode = inst.episode + 1;
                    let start = start_obs(self.setup, self.reset_obs, i, scenario, episode);
                    ch.obs_out[row].copy_from_slice(&start);
                    set_lane(obs, w, l, &start);
                    if scenario != inst.scenario {
                        let own = &mut ch.wires[b * ww..(b + 1) * ww];
                        set_wires(
                            own,
                            self.wires_max,
                            l,
                            &self.scenario_wires[scenario as usize],
                        );
                    }
                    *inst = Inst {
                        steps: 0,
                        ret: 0.0,
                        episode,
                        scenario,
                    };
                } else {
                    inst.steps = steps;
                    inst.ret = ret;
                }
            }
        }
    }
}

/// One block's step: the observation fields updated in place to the next observation, the
/// rewards and reward kinds returned. Lanes past `actions.len()` repeat its last action.
#[inline(always)]
fn step_block(
    dh: &DhLanes,
    c: &Consts,
    obs: &mut [F],
    wires: &[F],
    actions: &[[f32; JOINTS]],
) -> Lanes {
    let zero = F::zero();
    let inf = F::splat(f32::INFINITY);
    let mut q_l = [zero; JOINTS];
    let mut goal = [zero; JOINTS];
    let mut d_l = [zero; JOINTS];
    q_l.copy_from_slice(&obs[..JOINTS]);
    goal.copy_from_slice(&obs[2 * JOINTS..3 * JOINTS]);
    d_l.copy_from_slice(&obs[3 * JOINTS..4 * JOINTS]);
    let mut a = [F::zero(); JOINTS];
    for l in 0..LANES {
        let act = &actions[l.min(actions.len() - 1)];
        for j in 0..JOINTS {
            a[j].0[l] = act[j];
        }
    }
    // eq. 12: q = q_l + α_s · clip(a).
    let lim = F::splat(c.action_limit);
    let mut q = q_l;
    for j in 0..JOINTS {
        q[j] = a[j].clamp(-lim, lim).mul_add(F::splat(c.step_size), q_l[j]);
    }
    let pts = points(dh, &q);
    let mut all = [[zero; 3]; JOINTS + 1];
    all[1..].copy_from_slice(&pts);
    // Per link: distance to the nearest wire, smallest margin and its vector.
    let mut dist2 = [inf; JOINTS];
    let mut margin = [inf; JOINTS];
    let mut vector = [[zero; 3]; JOINTS];
    let mut vnorm2 = [zero; JOINTS];
    let wires_n = wires.len() / WIRE_FIELDS;
    for i in 0..JOINTS {
        let (inv_a, same) = c.links[i];
        if same {
            dist2[i] = dist2[i - 1];
            margin[i] = margin[i - 1];
            vector[i] = vector[i - 1];
            vnorm2[i] = vnorm2[i - 1];
            continue;
        }
        for k in 0..wires_n {
            let wf = &wires[k * WIRE_FIELDS..(k + 1) * WIRE_FIELDS];
            let (wp, wd) = ([wf[0], wf[1], wf[2]], [wf[3], wf[4], wf[5]]);
            let (d2, g) = if inv_a == 0.0 {
                // A point (a DH row with a = d = 0).
                point_distance2(all[i], wp, wd, wf[6])
            } else {
                segment_distance2(all[i], all[i + 1], F::splat(inv_a), wp, wd, wf[6])
            };
            let m = d2.sqrt() - wf[7];
            dist2[i] = dist2[i].min(d2);
            let nearer = m.lt(margin[i]);
            margin[i] = nearer.select(m, margin[i]);
            if c.extended {
                for x in 0..3 {
                    // From the link to the wire: Q(t) − P(s) = −g.
                    vector[i][x] = nearer.select(-g[x], vector[i][x]);
                }
                vnorm2[i] = nearer.select(d2, vnorm2[i]);
            }
        }
    }
    let cap = F::splat(c.cap);
    let mut d = dist2;
    for i in 0..JOINTS {
        d[i] = dist2[i].sqrt().min(cap);
    }
    let mut min_margin = inf;
    for m in margin {
        min_margin = min_margin.min(m);
    }
    let collided = min_margin.lt(zero);
    // Success, range, collision, in this order; else R_o.
    let mut err2 = zero;
    let mut out_of_range = M::none();
    let mut r_q = zero;
    // α₁ = k / clip(|e|/π, lo, hi) = kπ / clip(|e|, lo π, hi π): one division.
    let (lo, hi) = (F::splat(c.clip_min_pi), F::splat(c.clip_max_pi));
    let k_pi = F::splat(c.guide_gain_pi);
    for j in 0..JOINTS {
        let err = q[j] - goal[j];
        let err_l = q_l[j] - goal[j];
        err2 = err.mul_add(err, err2);
        out_of_range = out_of_range
            .or(q[j].le(F::splat(c.q_min[j])))
            .or(q[j].ge(F::splat(c.q_max[j])));
        let alpha = k_pi / err.abs().clamp(lo, hi);
        r_q = (alpha * err_l.mul_add(err_l, -(err * err))) + r_q;
    }
    let success = err2.sqrt().lt(F::splat(c.success_tolerance));
    let mut r_o = r_q.le(zero).select(r_q + c.reward_no_progress, r_q);
    if c.proximity_penalty > 0.0 {
        let near = (min_margin / c.proximity_range).clamp(zero, F::splat(1.0));
        r_o -= (F::splat(1.0) - near) * c.proximity_penalty;
    }
    let reward = success.select(
        F::splat(c.reward_success),
        out_of_range.select(
            F::splat(c.reward_out),
            collided.select(F::splat(c.reward_collision), r_o),
        ),
    );
    let mut kind = [0u8; LANES];
    for l in 0..LANES {
        kind[l] = if success.lane(l) {
            1
        } else if out_of_range.lane(l) {
            2
        } else if collided.lane(l) {
            3
        } else {
            0
        };
    }
    // The next observation: [q, q_l, q_g, d, d_l] (and the wire vectors at q).
    for j in 0..JOINTS {
        obs[j] = q[j];
        obs[JOINTS + j] = q_l[j];
        obs[3 * JOINTS + j] = d[j];
        obs[4 * JOINTS + j] = d_l[j];
    }
    if c.extended {
        for i in 0..JOINTS {
            // Along the vector, the margin long (0 in collision or where it is 0), then
            // scaled down to the cap.
            let len = margin[i].max(zero);
            let norm = vnorm2[i].sqrt();
            let scale = norm.gt(zero).select(len / norm, zero);
            let capped = len
                .gt(cap)
                .and(len.lt(inf))
                .select(cap / len, F::splat(1.0));
            for k in 0..3 {
                obs[OBS + 3 * i + k] = vector[i][k] * scale * capped;
            }
        }
    }
    Lanes { reward, kind }
}
