// segdist: pairs of segments → exact minimum distance (mode 0: n floats) or the shortest
// vector from the first segment to the second (mode 1: n × 3 floats). Twin:
// src/model/geometry.rs (segment_distance, segment_vector). Input: n × 12 floats (p1, q1, p2,
// q2).

struct SegdistParams {
    n: u32,
    mode: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> params: SegdistParams;
@group(0) @binding(1) var<storage, read> pairs: array<f32>;
@group(0) @binding(2) var<storage, read_write> out: array<f32>;

fn corner(i: u32, c: u32) -> vec3<f32> {
    let o = i * 12u + c * 3u;
    return vec3<f32>(pairs[o], pairs[o + 1u], pairs[o + 2u]);
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = item_index(gid, groups);
    if (i >= params.n) {
        return;
    }
    if (params.mode == 1u) {
        let v = segment_vector(corner(i, 0u), corner(i, 1u), corner(i, 2u), corner(i, 3u));
        out[3u * i] = v.x;
        out[3u * i + 1u] = v.y;
        out[3u * i + 2u] = v.z;
    } else {
        out[i] = segment_distance(corner(i, 0u), corner(i, 1u), corner(i, 2u), corner(i, 3u));
    }
}
