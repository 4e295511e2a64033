// Link–wire clearance over a slice of the wire list, shared by the kernels that see wires
// (clearance, sextic_fitness, env). Twin: src/model/geometry.rs (link_clearance). Each of those
// kernels declares the module-scope storage array `wires: array<Wire>` this code reads.

struct LinkClearance {
    // Distance to the nearest wire (NO_WIRE_DISTANCE when the slice is empty).
    distance: f32,
    // Smallest distance − threshold over the slice.
    margin: f32,
    // No wire closer than its threshold (eq. 1 is strict).
    free: bool,
}

fn link_clearance(a: vec3<f32>, b: vec3<f32>, first: u32, count: u32) -> LinkClearance {
    var c = LinkClearance(NO_WIRE_DISTANCE, NO_WIRE_DISTANCE, true);
    for (var w = 0u; w < count; w = w + 1u) {
        let wire = wires[first + w];
        let d = segment_distance(a, b, wire.p, wire.q);
        c.distance = min(c.distance, d);
        c.margin = min(c.margin, d - wire.threshold);
        if (d < wire.threshold) {
            c.free = false;
        }
    }
    return c;
}

// The extended observation's vector from link a → b to its nearest wire of the slice by
// margin (distance − threshold; the first of equal ones): along the shortest segment between
// them, the margin long (0 in collision), scaled to length `cap` when longer; zero for an
// empty slice. Twin: src/model/geometry.rs (link_wire_vectors).
fn link_wire_vector(a: vec3<f32>, b: vec3<f32>, first: u32, count: u32, cap: f32) -> vec3<f32> {
    var best = vec3<f32>(0.0, 0.0, 0.0);
    var best_m = NO_WIRE_DISTANCE;
    for (var w = 0u; w < count; w = w + 1u) {
        let wire = wires[first + w];
        let v = segment_vector(a, b, wire.p, wire.q);
        let d = length(v);
        let m = d - wire.threshold;
        if (m < best_m) {
            best_m = m;
            best = vec3<f32>(0.0, 0.0, 0.0);
            if (d > 0.0) {
                best = v * (max(m, 0.0) / d);
            }
        }
    }
    let len = max(best_m, 0.0);
    if (count > 0u && len > cap) {
        best = best * (cap / len);
    }
    return best;
}

// The smallest margin m over the links a → b (pts) and the wires of the slice
// (NO_WIRE_DISTANCE for an empty one; the first link, then the first wire, of equal ones) and
// the gradient observation's ∂m/∂q_j (cm/rad): −(u/|u|) · (z_j × (a − p_j)) for j up to the
// link's index, 0 after, with a the link's point nearest the wire and u the vector from it to
// the wire; zero for an empty slice and where u = 0. Twin: src/model/geometry.rs
// (tightest_margin, margin_gradient).
struct TightestMargin {
    margin: f32,
    gradient: array<f32, JOINTS>,
}

fn tightest_margin(pts: array<vec3<f32>, POINTS>, axes: array<vec3<f32>, JOINTS>, first: u32, count: u32) -> TightestMargin {
    var points = pts;
    var z = axes;
    var out: TightestMargin;
    var best_m = NO_WIRE_DISTANCE;
    var link = JOINTS;
    var best = ClosestPair(vec3<f32>(0.0, 0.0, 0.0), vec3<f32>(0.0, 0.0, 0.0));
    for (var i = 0u; i < JOINTS; i = i + 1u) {
        for (var w = 0u; w < count; w = w + 1u) {
            let wire = wires[first + w];
            let c = segment_closest(points[i], points[i + 1u], wire.p, wire.q);
            let m = length(c.u) - wire.threshold;
            if (m < best_m) {
                best_m = m;
                link = i;
                best = c;
            }
        }
    }
    out.margin = best_m;
    for (var j = 0u; j < JOINTS; j = j + 1u) {
        out.gradient[j] = 0.0;
    }
    if (link < JOINTS) {
        out.gradient = pair_gradient(points, z, link, best);
    }
    return out;
}

// The gradient over the joints of one link–wire pair's margin: link `link` at c.a, nearest the
// wire at c.u from it, −(u/|u|) · (z_j × (a − p_j)) for j up to the link, 0 after, zero where
// u = 0. Twin: src/model/geometry.rs (pair_gradient).
fn pair_gradient(pts: array<vec3<f32>, POINTS>, axes: array<vec3<f32>, JOINTS>, link: u32, c: ClosestPair) -> array<f32, JOINTS> {
    var points = pts;
    var z = axes;
    var g: array<f32, JOINTS>;
    let d = length(c.u);
    for (var j = 0u; j < JOINTS; j = j + 1u) {
        g[j] = 0.0;
        if (j <= link && d > 0.0) {
            g[j] = dot(-c.u / d, cross(z[j], c.a - points[j]));
        }
    }
    return g;
}

// The step dq projected onto the half-space m + g · dq ≥ s (then clipped to ±limit) when the
// first-order margin m + g · dq falls below s (`moved`), unchanged otherwise and where g = 0.
// Twin: src/model/geometry.rs (shield).
struct Projected {
    dq: array<f32, JOINTS>,
    moved: bool,
}

fn project_step(dq_in: array<f32, JOINTS>, m: f32, g: array<f32, JOINTS>, s: f32, limit: f32) -> Projected {
    var out = Projected(dq_in, false);
    var predicted = m;
    var gg = 0.0;
    for (var j = 0u; j < JOINTS; j = j + 1u) {
        predicted = predicted + g[j] * dq_in[j];
        gg = gg + g[j] * g[j];
    }
    if (predicted < s && gg > 0.0) {
        let k = (s - predicted) / gg;
        for (var j = 0u; j < JOINTS; j = j + 1u) {
            out.dq[j] = clamp(dq_in[j] + k * g[j], -limit, limit);
        }
        out.moved = true;
    }
    return out;
}

// The shield over every pair and along the step (env.shield = "all"): the step dq from q_l
// projected onto each pair's half-space m_p + g_p · dq ≥ s in turn (then clipped to ±limit),
// SHIELD_SWEEPS sweeps; then halved while the clearance at SHIELD_ALONG of it touches a wire,
// SHIELD_HALVINGS times, else not taken. Twin: src/model/shield.rs (shield_all).
fn shield_all(dh: array<DhRow, JOINTS>, q_l: array<f32, JOINTS>, dq_in: array<f32, JOINTS>, first: u32, count: u32, s: f32, limit: f32) -> array<f32, JOINTS> {
    var dq = dq_in;
    if (count == 0u) {
        return dq;
    }
    var points = joint_points(dh, q_l);
    var z = joint_axes(dh, q_l);
    for (var sweep = 0u; sweep < SHIELD_SWEEPS; sweep = sweep + 1u) {
        var moved = false;
        for (var i = 0u; i < JOINTS; i = i + 1u) {
            for (var w = 0u; w < count; w = w + 1u) {
                let wire = wires[first + w];
                let c = segment_closest(points[i], points[i + 1u], wire.p, wire.q);
                // Each pair's projection is the tightest-pair shield's, on that pair.
                let p = project_step(dq, length(c.u) - wire.threshold, pair_gradient(points, z, i, c), s, limit);
                dq = p.dq;
                moved = moved || p.moved;
            }
        }
        if (!moved) {
            break;
        }
    }
    for (var h = 0u; h < SHIELD_HALVINGS; h = h + 1u) {
        if (!step_touches(dh, q_l, dq, first, count)) {
            return dq;
        }
        for (var j = 0u; j < JOINTS; j = j + 1u) {
            dq[j] = dq[j] * 0.5;
        }
    }
    if (step_touches(dh, q_l, dq, first, count)) {
        for (var j = 0u; j < JOINTS; j = j + 1u) {
            dq[j] = 0.0;
        }
    }
    return dq;
}

// Whether the arm touches a wire of the slice at SHIELD_ALONG of the step dq from q_l.
fn step_touches(dh: array<DhRow, JOINTS>, q_l: array<f32, JOINTS>, dq: array<f32, JOINTS>, first: u32, count: u32) -> bool {
    var along = SHIELD_ALONG;
    for (var a = 0u; a < SHIELD_ALONG_COUNT; a = a + 1u) {
        var q: array<f32, JOINTS>;
        for (var j = 0u; j < JOINTS; j = j + 1u) {
            q[j] = q_l[j] + along[a] * dq[j];
        }
        let pts = joint_points(dh, q);
        for (var link = 0u; link < JOINTS; link = link + 1u) {
            if (link_clearance(pts[link], pts[link + 1u], first, count).margin < 0.0) {
                return true;
            }
        }
    }
    return false;
}

