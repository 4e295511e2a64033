// Shared WGSL for every psac kernel: DH kinematics, segment distances, the sextic basis.
// Rust prepends the constants JOINTS, POINTS, WORKGROUP_SIZE and NO_WIRE_DISTANCE
// (src/gpu/shader.rs); the host structs mirroring these are in src/kernels/mod.rs.
// Twin of src/model/{robot,geometry,trajectory}.rs; conventions as stated there.

// One standard DH row, with sin/cos of the twist precomputed in float64 on the host.
struct DhRow {
    sin_alpha: f32,
    cos_alpha: f32,
    a: f32,
    d: f32,
    offset: f32,
    _pad0: f32,
    _pad1: f32,
    _pad2: f32,
}

// A wire capsule: end points and the collision threshold r_L + r_O + r_safe (host float64).
struct Wire {
    p: vec3<f32>,
    threshold: f32,
    q: vec3<f32>,
    _pad: f32,
}

// Per-particle result of sextic_fitness (read by the PSO kernels too).
struct FitnessOut {
    dtheta: array<f32, JOINTS>,
    sum_dtheta: f32,
    path_length: f32,
    f: f32,
    min_clearance: f32,
    f_ob: u32,
    _pad: u32,
}

const TWO_PI: f32 = 6.283185307179586;

// The item index of this invocation for a 2-D dispatch of WORKGROUP_SIZE-wide groups.
fn item_index(gid: vec3<u32>, groups: vec3<u32>) -> u32 {
    return gid.x + gid.y * groups.x * WORKGROUP_SIZE;
}

// Angle reduced to [-π, π] before sin/cos: GPU sin/cos are only accurate on that range.
fn wrap_angle(x: f32) -> f32 {
    return x - TWO_PI * round(x / TWO_PI);
}

// Joint origins p_0..p_6: T_i = T_{i-1} · Rz(θ_i) Tz(d_i) Tx(a_i) Rx(α_i), θ_i = q_i + offset_i.
fn joint_points(dh: array<DhRow, JOINTS>, q: array<f32, JOINTS>) -> array<vec3<f32>, POINTS> {
    var rows = dh;
    var qs = q;
    var pts: array<vec3<f32>, POINTS>;
    var r = mat3x3<f32>(vec3<f32>(1.0, 0.0, 0.0), vec3<f32>(0.0, 1.0, 0.0), vec3<f32>(0.0, 0.0, 1.0));
    var p = vec3<f32>(0.0, 0.0, 0.0);
    pts[0] = p;
    for (var j = 0u; j < JOINTS; j = j + 1u) {
        let row = rows[j];
        let a_rot = dh_rotation(row, qs[j]);
        // Its translation: (a cos θ, a sin θ, d), the rotation's first column times a.
        p = p + r * vec3<f32>(row.a * a_rot[0].x, row.a * a_rot[0].y, row.d);
        r = r * a_rot;
        pts[j + 1u] = p;
    }
    return pts;
}

// The rotation of A_i = Rz(θ_i) Tz(d_i) Tx(a_i) Rx(α_i), column by column, θ_i = q_i + offset_i.
fn dh_rotation(row: DhRow, q: f32) -> mat3x3<f32> {
    let th = wrap_angle(q + row.offset);
    let st = sin(th);
    let ct = cos(th);
    let sa = row.sin_alpha;
    let ca = row.cos_alpha;
    return mat3x3<f32>(
        vec3<f32>(ct, st, 0.0),
        vec3<f32>(-st * ca, ct * ca, sa),
        vec3<f32>(st * sa, -ct * sa, ca),
    );
}

// Distance from p to the segment a → b (a point when a = b).
fn point_segment_distance(p: vec3<f32>, a: vec3<f32>, b: vec3<f32>) -> f32 {
    let ab = b - a;
    let len2 = dot(ab, ab);
    var t = 0.0;
    if (len2 > 0.0) {
        t = clamp(dot(p - a, ab) / len2, 0.0, 1.0);
    }
    return length(a + ab * t - p);
}

// Exact segment–segment distance: the smallest of the four end-point candidates and, for
// non-parallel lines, the interior critical point when it lies inside both segments.
fn segment_distance(p1: vec3<f32>, q1: vec3<f32>, p2: vec3<f32>, q2: vec3<f32>) -> f32 {
    var best = min(
        min(point_segment_distance(p1, p2, q2), point_segment_distance(q1, p2, q2)),
        min(point_segment_distance(p2, p1, q1), point_segment_distance(q2, p1, q1)),
    );
    let st = interior_point(p1, q1, p2, q2);
    if (st.z > 0.0) {
        best = min(best, length(p1 + (q1 - p1) * st.x - p2 - (q2 - p2) * st.y));
    }
    return best;
}

// The interior critical point (s, t, 1) of two non-parallel segments' lines when it lies
// strictly inside both segments, else (0, 0, 0): with n = d1 × d2 and w = p2 − p1,
// s = ((w × d2)·n)/|n|², t = ((w × d1)·n)/|n|². Twin: src/model/geometry.rs (interior_point).
fn interior_point(p1: vec3<f32>, q1: vec3<f32>, p2: vec3<f32>, q2: vec3<f32>) -> vec3<f32> {
    let d1 = q1 - p1;
    let d2 = q2 - p2;
    let n = cross(d1, d2);
    let nn = dot(n, n);
    if (nn > 0.0) {
        let w = p2 - p1;
        let s = dot(cross(w, d2), n) / nn;
        let t = dot(cross(w, d1), n) / nn;
        if (s > 0.0 && s < 1.0 && t > 0.0 && t < 1.0) {
            return vec3<f32>(s, t, 1.0);
        }
    }
    return vec3<f32>(0.0, 0.0, 0.0);
}

// The point of a → b nearest p.
fn segment_nearest(p: vec3<f32>, a: vec3<f32>, b: vec3<f32>) -> vec3<f32> {
    let ab = b - a;
    let len2 = dot(ab, ab);
    var t = 0.0;
    if (len2 > 0.0) {
        t = clamp(dot(p - a, ab) / len2, 0.0, 1.0);
    }
    return a + ab * t;
}

// The shortest vector from segment p1 → q1 to segment p2 → q2 (its length is
// segment_distance): the candidates of segment_distance, the shortest kept, the first of equal
// ones. Twin: src/model/geometry.rs (segment_vector).
fn segment_vector(p1: vec3<f32>, q1: vec3<f32>, p2: vec3<f32>, q2: vec3<f32>) -> vec3<f32> {
    return segment_closest(p1, q1, p2, q2).u;
}

// segment_vector with the point of p1 → q1 it starts from.
struct ClosestPair {
    a: vec3<f32>,
    u: vec3<f32>,
}

// Twin: src/model/geometry.rs (segment_closest).
fn segment_closest(p1: vec3<f32>, q1: vec3<f32>, p2: vec3<f32>, q2: vec3<f32>) -> ClosestPair {
    var best = ClosestPair(p1, segment_nearest(p1, p2, q2) - p1);
    var c = ClosestPair(q1, segment_nearest(q1, p2, q2) - q1);
    if (dot(c.u, c.u) < dot(best.u, best.u)) {
        best = c;
    }
    var n = segment_nearest(p2, p1, q1);
    c = ClosestPair(n, p2 - n);
    if (dot(c.u, c.u) < dot(best.u, best.u)) {
        best = c;
    }
    n = segment_nearest(q2, p1, q1);
    c = ClosestPair(n, q2 - n);
    if (dot(c.u, c.u) < dot(best.u, best.u)) {
        best = c;
    }
    let st = interior_point(p1, q1, p2, q2);
    if (st.z > 0.0) {
        c = ClosestPair(p1 + (q1 - p1) * st.x, p2 + (q2 - p2) * st.y - p1 - (q1 - p1) * st.x);
        if (dot(c.u, c.u) < dot(best.u, best.u)) {
            best = c;
        }
    }
    return best;
}

// Joint axes z_0..z_5 in base coordinates (the base's z, then frames 1..5's), for the frames
// of joint_points. Twin: src/model/geometry.rs (joint_axis).
fn joint_axes(dh: array<DhRow, JOINTS>, q: array<f32, JOINTS>) -> array<vec3<f32>, JOINTS> {
    var rows = dh;
    var qs = q;
    var axes: array<vec3<f32>, JOINTS>;
    var r = mat3x3<f32>(vec3<f32>(1.0, 0.0, 0.0), vec3<f32>(0.0, 1.0, 0.0), vec3<f32>(0.0, 0.0, 1.0));
    for (var j = 0u; j < JOINTS; j = j + 1u) {
        axes[j] = r[2];
        r = r * dh_rotation(rows[j], qs[j]);
    }
    return axes;
}

// θ at normalised time s = t/T of a sextic given in the scaled boundary form
// (θ0, θT, V0 = θ̇0·T, A0 = θ̈0·T², VT = θ̇T·T, AT = θ̈T·T², B = a6·T⁶): the quintic Hermite
// basis plus B·(s(s−1))³. Every term stays O(its own size), so float32 keeps its precision.
fn sextic_theta(th0: f32, tht: f32, v0: f32, a0: f32, vt: f32, at: f32, b: f32, s: f32) -> f32 {
    let h = tht - th0 - v0 - 0.5 * a0;
    let hv = vt - v0 - a0;
    let ha = at - a0;
    let s3 = s * s * s;
    let ph = s3 * (10.0 + s * (-15.0 + 6.0 * s));
    let pv = s3 * (-4.0 + s * (7.0 - 3.0 * s));
    let pa = 0.5 * s3 * (1.0 - s) * (1.0 - s);
    let u = s * (s - 1.0);
    return th0 + s * (v0 + 0.5 * a0 * s) + h * ph + hv * pv + ha * pa + b * u * u * u;
}

// Counter-based random numbers (twin: src/rng.rs): a PCG hash chained over a 64-bit seed and
// three counters, so that every (seed, a, b, c) names one reproducible value on any device.
fn pcg_hash(v: u32) -> u32 {
    let state = v * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

fn rand_u32(seed_lo: u32, seed_hi: u32, a: u32, b: u32, c: u32) -> u32 {
    return pcg_hash(seed_lo ^ pcg_hash(seed_hi ^ pcg_hash(a ^ pcg_hash(b ^ pcg_hash(c)))));
}

// Uniform in [0, 1) with 24 random bits (exact in float32).
fn rand_unit(seed_lo: u32, seed_hi: u32, a: u32, b: u32, c: u32) -> f32 {
    return f32(rand_u32(seed_lo, seed_hi, a, b, c) >> 8u) * (1.0 / 16777216.0);
}
