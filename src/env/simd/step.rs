//! One step of a chunk of blocks of 16 instances: kinematics, clearance, reward, termination
//! and the next observation, in lanes.

use super::*;

/// What the lanes need besides the state.
#[derive(Debug, Clone)]
pub(super) struct Consts {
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
    pub(super) links: [(f32, bool); JOINTS],
}

impl Consts {
    /// The constants of `setup`: its reward's terms and limits as float32, and its arm's links.
    pub(super) fn new(setup: &EnvSetup, dh: &DhLanes) -> Consts {
        let r = &setup.reward;
        let links = std::array::from_fn(|i| {
            let row = r.robot.dh[i];
            let same = i > 0 && !dh.row_moves(i) && !dh.row_moves(i - 1);
            (inv_or_zero((row.a * row.a + row.d * row.d) as f32), same)
        });
        Consts {
            step_size: setup.step_size as f32,
            action_limit: setup.action_limit as f32,
            cap: setup.distance_cap as f32,
            success_tolerance: r.success_tolerance as f32,
            q_min: r.q_min.map(|x| x as f32),
            q_max: r.q_max.map(|x| x as f32),
            reward_success: r.terms.reward_success as f32,
            reward_out: r.terms.reward_out_of_range as f32,
            reward_collision: r.terms.reward_collision as f32,
            reward_no_progress: r.terms.reward_no_progress as f32,
            guide_gain_pi: (r.terms.guide_gain * std::f64::consts::PI) as f32,
            clip_min_pi: (r.terms.guide_clip_min * std::f64::consts::PI) as f32,
            clip_max_pi: (r.terms.guide_clip_max * std::f64::consts::PI) as f32,
            proximity_penalty: r.terms.proximity_penalty as f32,
            proximity_range: r.terms.proximity_range as f32,
            extended: setup.observation.has_wire_vectors(),
            links,
        }
    }
}

/// Everything a chunk of blocks reads.
pub(super) struct Ctx<'a> {
    pub(super) dh: &'a DhLanes,
    pub(super) c: &'a Consts,
    pub(super) setup: &'a EnvSetup,
    pub(super) reset_obs: &'a [Vec<f32>],
    pub(super) scenario_wires: &'a [Vec<[f32; WIRE_FIELDS]>],
    pub(super) width: usize,
    pub(super) wires_max: usize,
    pub(super) isa: Isa,
}

/// A chunk of blocks and their slices of the step's output.
pub(super) struct Chunk<'a> {
    pub(super) first: usize,
    pub(super) obs: &'a mut [F],
    pub(super) wires: &'a mut [F],
    pub(super) inst: &'a mut [Inst],
    pub(super) actions: &'a [[f32; JOINTS]],
    pub(super) next_obs: &'a mut [f32],
    pub(super) obs_out: &'a mut [f32],
    pub(super) reward: &'a mut [f32],
    pub(super) kind: &'a mut [RewardKind],
    pub(super) terminated: &'a mut [bool],
    pub(super) truncated: &'a mut [bool],
    pub(super) episode: &'a mut [Option<Episode>],
}

/// One block's step results per lane, before the episode bookkeeping.
struct Lanes {
    reward: F,
    kind: [u8; LANES],
}

impl Ctx<'_> {
    pub(super) fn run(&self, ch: Chunk<'_>) {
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
