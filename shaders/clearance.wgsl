// clearance: joint origins × wires → per-link distance to the nearest wire, the smallest
// margin (distance − threshold) and f_ob. Twin: src/model/geometry.rs (link_clearance).
// Input points: n × POINTS × 3 floats. Link i is p_{i-1} → p_i.

struct ClearanceParams {
    n: u32,
    n_wires: u32,
    _pad0: u32,
    _pad1: u32,
}

struct ClearanceOut {
    distance: array<f32, JOINTS>,
    min_margin: f32,
    f_ob: u32,
}

@group(0) @binding(0) var<uniform> params: ClearanceParams;
@group(0) @binding(1) var<storage, read> points_in: array<f32>;
@group(0) @binding(2) var<storage, read> wires: array<Wire>;
@group(0) @binding(3) var<storage, read_write> out: array<ClearanceOut>;

fn point_at(i: u32, k: u32) -> vec3<f32> {
    let o = (i * POINTS + k) * 3u;
    return vec3<f32>(points_in[o], points_in[o + 1u], points_in[o + 2u]);
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = item_index(gid, groups);
    if (i >= params.n) {
        return;
    }
    var result: ClearanceOut;
    result.min_margin = NO_WIRE_DISTANCE;
    result.f_ob = 1u;
    var a = point_at(i, 0u);
    for (var link = 0u; link < JOINTS; link = link + 1u) {
        let b = point_at(i, link + 1u);
        let c = link_clearance(a, b, 0u, params.n_wires);
        result.distance[link] = c.distance;
        result.min_margin = min(result.min_margin, c.margin);
        if (!c.free) {
            result.f_ob = 0u;
        }
        a = b;
    }
    out[i] = result;
}
