// sextic_fitness: PSO decision vectors x = (a6_1..a6_6, T) → eq. 10, fused: sextic samples,
// FK, clearance over all links and wires, Δθ, ΔL, f and the minimum clearance per particle.
// Each particle names its scenario (start, goal, end derivatives, its slice of the wires).
// Twin: src/model/fitness.rs (evaluate_fitness). Only the per-particle results are written.

struct FitnessParams {
    dh: array<DhRow, JOINTS>,
    n: u32,
    samples: u32,
    eta1: f32,
    eta2: f32,
    penalty: f32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

struct Scenario {
    start: array<f32, JOINTS>,
    goal: array<f32, JOINTS>,
    start_velocity: array<f32, JOINTS>,
    start_acceleration: array<f32, JOINTS>,
    goal_velocity: array<f32, JOINTS>,
    goal_acceleration: array<f32, JOINTS>,
    wire_offset: u32,
    wire_count: u32,
}

@group(0) @binding(0) var<uniform> params: FitnessParams;
@group(0) @binding(1) var<storage, read> x_in: array<f32>;
@group(0) @binding(2) var<storage, read> scenario_of: array<u32>;
@group(0) @binding(3) var<storage, read> scenarios: array<Scenario>;
@group(0) @binding(4) var<storage, read> wires: array<Wire>;
@group(0) @binding(5) var<storage, read_write> out: array<FitnessOut>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = item_index(gid, groups);
    if (i >= params.n) {
        return;
    }
    let sc = scenarios[scenario_of[i]];
    let duration = x_in[i * (JOINTS + 1u) + JOINTS];
    let t2 = duration * duration;
    let t6 = t2 * t2 * t2;
    // The sextic of each joint in scaled form: V = θ̇·T, A = θ̈·T², B = a6·T⁶.
    var th0: array<f32, JOINTS>;
    var tht: array<f32, JOINTS>;
    var v0: array<f32, JOINTS>;
    var a0: array<f32, JOINTS>;
    var vt: array<f32, JOINTS>;
    var at: array<f32, JOINTS>;
    var b: array<f32, JOINTS>;
    for (var j = 0u; j < JOINTS; j = j + 1u) {
        th0[j] = sc.start[j];
        tht[j] = sc.goal[j];
        v0[j] = sc.start_velocity[j] * duration;
        a0[j] = sc.start_acceleration[j] * t2;
        vt[j] = sc.goal_velocity[j] * duration;
        at[j] = sc.goal_acceleration[j] * t2;
        b[j] = x_in[i * (JOINTS + 1u) + j] * t6;
    }
    var result: FitnessOut;
    result.min_clearance = NO_WIRE_DISTANCE;
    result.f_ob = 1u;
    result.path_length = 0.0;
    var prev_q: array<f32, JOINTS>;
    var prev_p6 = vec3<f32>(0.0, 0.0, 0.0);
    for (var j = 0u; j < JOINTS; j = j + 1u) {
        result.dtheta[j] = 0.0;
    }
    let last = f32(params.samples - 1u);
    for (var k = 0u; k < params.samples; k = k + 1u) {
        let s = f32(k) / last;
        var q: array<f32, JOINTS>;
        for (var j = 0u; j < JOINTS; j = j + 1u) {
            q[j] = sextic_theta(th0[j], tht[j], v0[j], a0[j], vt[j], at[j], b[j], s);
        }
        let pts = joint_points(params.dh, q);
        for (var link = 0u; link < JOINTS; link = link + 1u) {
            let c = link_clearance(pts[link], pts[link + 1u], sc.wire_offset, sc.wire_count);
            result.min_clearance = min(result.min_clearance, c.margin);
            if (!c.free) {
                result.f_ob = 0u;
            }
        }
        if (k > 0u) {
            for (var j = 0u; j < JOINTS; j = j + 1u) {
                result.dtheta[j] = result.dtheta[j] + abs(q[j] - prev_q[j]);
            }
            result.path_length = result.path_length + length(pts[JOINTS] - prev_p6);
        }
        prev_q = q;
        prev_p6 = pts[JOINTS];
    }
    var sum = 0.0;
    for (var j = 0u; j < JOINTS; j = j + 1u) {
        sum = sum + result.dtheta[j];
    }
    result.sum_dtheta = sum;
    // eq. 10: f = −f_ob / (η1 ΣΔθ + η2 ΔL); a colliding path scores 0 (+ the graded penalty).
    var f = 0.0;
    if (result.f_ob == 1u) {
        f = -1.0 / (params.eta1 * sum + params.eta2 * result.path_length);
    }
    if (params.penalty > 0.0 && result.min_clearance < 0.0) {
        f = f + params.penalty * (-result.min_clearance);
    }
    result.f = f;
    out[i] = result;
}
