// env: one step of N environment instances (SPEC §5), masked auto-reset in the same step.
// Twin: src/env/cpu.rs (over src/model/reward.rs). Per instance i:
//   q_l = obs.q, q = q_l + step_size · clamp(a, −action_limit, action_limit), through the
//   safety shield when shield_margin > 0 (twin: src/model/geometry.rs, shield);
//   d = per-link distance to the nearest wire at q (capped for the observation);
//   reward and kind per SPEC §5 (success, out of range, collision, progress);
//   next_obs = [q, q_l, q_g, d, d_l] is the true next observation (for the replay buffer),
//   with obs_width = OBS + WIRE_VECTORS (extended) then per link the capped vector to its
//   nearest wire at q, the link's margin long, and with obs_width = OBS + WIRE_VECTORS + JOINTS
//   (gradient) then per joint the derivative of the smallest link margin at q;
//   terminated = kind ≠ none; truncated = the time limit without termination;
//   a finished instance moves on to its next scenario (scenario_of[i] + scenario_stride, mod
//   scenario_count; a stride of 0 keeps it) and resets there: obs = [q_s, q_s, q_g, d_s, d_s]
//   (and the start's vectors, extended, and its margin gradient), its episode counters zeroed.
// Observation layout: obs_width floats per instance (OBS = 30, OBS + WIRE_VECTORS = 48
// extended, or 54 gradient), row-major [N, obs_width].

struct EnvParams {
    dh: array<DhRow, JOINTS>,
    q_min: array<vec4<f32>, 2>,
    q_max: array<vec4<f32>, 2>,
    n: u32,
    max_steps: u32,
    scenario_count: u32,
    scenario_stride: u32,
    step_size: f32,
    action_limit: f32,
    success_tolerance: f32,
    distance_cap: f32,
    reward_success: f32,
    reward_out_of_range: f32,
    reward_collision: f32,
    reward_no_progress: f32,
    guide_gain: f32,
    guide_clip_min: f32,
    guide_clip_max: f32,
    obs_width: u32,
    proximity_penalty: f32,
    proximity_range: f32,
    shield_margin: f32,
    // 1: the shield over every pair and along the step (env.shield = "all"), 0: the tightest pair.
    shield_all: u32,
    // The shield's penalty per unit of action it changed (0 = none).
    shield_penalty: f32,
    _pad1: u32,
    _pad2: u32,
    _pad3: u32,
}

struct EnvScenario {
    start: array<f32, JOINTS>,
    goal: array<f32, JOINTS>,
    start_distance: array<f32, JOINTS>,
    start_vectors: array<f32, WIRE_VECTORS>,
    start_gradient: array<f32, JOINTS>,
    wire_offset: u32,
    wire_count: u32,
}

struct EpisodeState {
    steps: u32,
    ret: f32,
}

struct StepOut {
    reward: f32,
    kind: u32,
    terminated: u32,
    truncated: u32,
    episode_return: f32,
    episode_length: u32,
    // 1.0 when terminated, else 0.0 (the learner's float view of `terminated`).
    terminal: f32,
    // 0 while the episode goes on; else how it ended: 1 success, 2 collision,
    // 3 out of range, 4 time-out (OUTCOME_* constants).
    outcome: f32,
}

@group(0) @binding(0) var<uniform> params: EnvParams;
@group(0) @binding(1) var<storage, read> scenarios: array<EnvScenario>;
@group(0) @binding(2) var<storage, read> wires: array<Wire>;
@group(0) @binding(3) var<storage, read_write> scenario_of: array<u32>;
@group(0) @binding(4) var<storage, read> actions: array<f32>;
@group(0) @binding(5) var<storage, read_write> obs: array<f32>;
@group(0) @binding(6) var<storage, read_write> episodes: array<EpisodeState>;
@group(0) @binding(7) var<storage, read_write> next_obs: array<f32>;
@group(0) @binding(8) var<storage, read_write> step_out: array<StepOut>;

const PI: f32 = 3.14159265358979;

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = item_index(gid, groups);
    if (i >= params.n) {
        return;
    }
    let sc = scenarios[scenario_of[i]];
    let o = i * params.obs_width;
    let extended = params.obs_width > OBS;
    let gradient = params.obs_width > OBS + WIRE_VECTORS;
    var q: array<f32, JOINTS>;
    var q_l: array<f32, JOINTS>;
    var out_of_range = false;
    var goal_err2 = 0.0;
    var dq: array<f32, JOINTS>;
    for (var j = 0u; j < JOINTS; j = j + 1u) {
        q_l[j] = obs[o + j];
        // eq. 12: q ← q + α_s Δq, the action clipped to the action space.
        let a = clamp(actions[i * JOINTS + j], -params.action_limit, params.action_limit);
        dq[j] = params.step_size * a;
    }
    // The safety shield (beyond the paper; off at 0): a step whose first-order predicted
    // smallest margin falls below shield_margin moves along the margin's gradient at q_l.
    let raw = dq;
    if (params.shield_margin > 0.0 && params.shield_all != 0u) {
        dq = shield_all(params.dh, q_l, dq, sc.wire_offset, sc.wire_count, params.shield_margin, params.step_size * params.action_limit);
    } else if (params.shield_margin > 0.0) {
        let t = tightest_margin(joint_points(params.dh, q_l), joint_axes(params.dh, q_l), sc.wire_offset, sc.wire_count);
        dq = project_step(dq, t.margin, t.gradient, params.shield_margin, params.step_size * params.action_limit).dq;
    }
    for (var j = 0u; j < JOINTS; j = j + 1u) {
        q[j] = q_l[j] + dq[j];
        let e = q[j] - sc.goal[j];
        goal_err2 = goal_err2 + e * e;
        if (q[j] <= params.q_min[j / 4u][j % 4u] || q[j] >= params.q_max[j / 4u][j % 4u]) {
            out_of_range = true;
        }
    }
    // Per-link distance to the nearest wire, and f_ob.
    let pts = joint_points(params.dh, q);
    var d: array<f32, JOINTS>;
    var free = true;
    var min_margin = NO_WIRE_DISTANCE;
    for (var link = 0u; link < JOINTS; link = link + 1u) {
        let c = link_clearance(pts[link], pts[link + 1u], sc.wire_offset, sc.wire_count);
        d[link] = min(c.distance, params.distance_cap);
        free = free && c.free;
        min_margin = min(min_margin, c.margin);
    }
    // SPEC §5, in order: success, out of range, collision, the guided progress term.
    var reward = 0.0;
    var kind = KIND_NONE;
    if (sqrt(goal_err2) < params.success_tolerance) {
        reward = params.reward_success;
        kind = KIND_SUCCESS;
    } else if (out_of_range) {
        reward = params.reward_out_of_range;
        kind = KIND_OUT_OF_RANGE;
    } else if (!free) {
        reward = params.reward_collision;
        kind = KIND_COLLISION;
    } else {
        var r_q = 0.0;
        for (var j = 0u; j < JOINTS; j = j + 1u) {
            let e = q[j] - sc.goal[j];
            let e_l = q_l[j] - sc.goal[j];
            let alpha = params.guide_gain / clamp(abs(e) / PI, params.guide_clip_min, params.guide_clip_max);
            r_q = r_q + alpha * (e_l * e_l - e * e);
        }
        reward = r_q;
        if (r_q <= 0.0) {
            reward = r_q + params.reward_no_progress;
        }
        // Beyond the paper: the proximity cost (0 unless proximity_penalty > 0).
        if (params.proximity_penalty > 0.0) {
            reward = reward - params.proximity_penalty * (1.0 - clamp(min_margin / params.proximity_range, 0.0, 1.0));
        }
        // Beyond the paper: the shield's corrections as a cost (0 unless shield_penalty > 0).
        if (params.shield_penalty > 0.0) {
            var moved = 0.0;
            for (var j = 0u; j < JOINTS; j = j + 1u) {
                moved = moved + (dq[j] - raw[j]) * (dq[j] - raw[j]);
            }
            reward = reward - params.shield_penalty * sqrt(moved) / params.step_size;
        }
    }
    // The true next observation [q, q_l, q_g, d, d_l].
    for (var j = 0u; j < JOINTS; j = j + 1u) {
        next_obs[o + j] = q[j];
        next_obs[o + JOINTS + j] = q_l[j];
        next_obs[o + 2u * JOINTS + j] = sc.goal[j];
        next_obs[o + 3u * JOINTS + j] = d[j];
        next_obs[o + 4u * JOINTS + j] = obs[o + 3u * JOINTS + j];
    }
    if (extended) {
        for (var link = 0u; link < JOINTS; link = link + 1u) {
            let v = link_wire_vector(pts[link], pts[link + 1u], sc.wire_offset, sc.wire_count, params.distance_cap);
            for (var c = 0u; c < 3u; c = c + 1u) {
                next_obs[o + OBS + 3u * link + c] = v[c];
            }
        }
    }
    if (gradient) {
        let t = tightest_margin(pts, joint_axes(params.dh, q), sc.wire_offset, sc.wire_count);
        for (var j = 0u; j < JOINTS; j = j + 1u) {
            next_obs[o + OBS + WIRE_VECTORS + j] = t.gradient[j];
        }
    }
    var ep = episodes[i];
    ep.steps = ep.steps + 1u;
    ep.ret = ep.ret + reward;
    let terminated = kind != KIND_NONE;
    let truncated = !terminated && ep.steps >= params.max_steps;
    var result: StepOut;
    result.reward = reward;
    result.kind = kind;
    result.terminated = select(0u, 1u, terminated);
    result.truncated = select(0u, 1u, truncated);
    result.episode_return = ep.ret;
    result.episode_length = ep.steps;
    result.terminal = select(0.0, 1.0, terminated);
    var outcome = OUTCOME_NONE;
    if (kind == KIND_SUCCESS) {
        outcome = OUTCOME_SUCCESS;
    } else if (kind == KIND_COLLISION) {
        outcome = OUTCOME_COLLISION;
    } else if (kind == KIND_OUT_OF_RANGE) {
        outcome = OUTCOME_OUT_OF_RANGE;
    } else if (truncated) {
        outcome = OUTCOME_TIMEOUT;
    }
    result.outcome = outcome;
    step_out[i] = result;
    if (terminated || truncated) {
        // Masked auto-reset: the next observation the agent sees is the new episode's first,
        // on the next scenario in turn.
        var k = scenario_of[i];
        if (params.scenario_stride > 0u) {
            k = (k + params.scenario_stride) % params.scenario_count;
            scenario_of[i] = k;
        }
        let nsc = scenarios[k];
        for (var j = 0u; j < JOINTS; j = j + 1u) {
            obs[o + j] = nsc.start[j];
            obs[o + JOINTS + j] = nsc.start[j];
            obs[o + 2u * JOINTS + j] = nsc.goal[j];
            obs[o + 3u * JOINTS + j] = nsc.start_distance[j];
            obs[o + 4u * JOINTS + j] = nsc.start_distance[j];
        }
        if (extended) {
            for (var k = 0u; k < WIRE_VECTORS; k = k + 1u) {
                obs[o + OBS + k] = nsc.start_vectors[k];
            }
        }
        if (gradient) {
            for (var j = 0u; j < JOINTS; j = j + 1u) {
                obs[o + OBS + WIRE_VECTORS + j] = nsc.start_gradient[j];
            }
        }
        ep.steps = 0u;
        ep.ret = 0.0;
    } else {
        for (var j = 0u; j < params.obs_width; j = j + 1u) {
            obs[o + j] = next_obs[o + j];
        }
    }
    episodes[i] = ep;
}
