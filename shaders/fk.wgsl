// fk: joint configurations → joint origins p_0..p_6. Twin: src/model/robot.rs.
// Input q: n × JOINTS floats. Output: n × POINTS × 3 floats (x, y, z per point).

struct FkParams {
    dh: array<DhRow, JOINTS>,
    n: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> params: FkParams;
@group(0) @binding(1) var<storage, read> q_in: array<f32>;
@group(0) @binding(2) var<storage, read_write> points_out: array<f32>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = item_index(gid, groups);
    if (i >= params.n) {
        return;
    }
    var q: array<f32, JOINTS>;
    for (var j = 0u; j < JOINTS; j = j + 1u) {
        q[j] = q_in[i * JOINTS + j];
    }
    let pts = joint_points(params.dh, q);
    for (var k = 0u; k < POINTS; k = k + 1u) {
        let o = (i * POINTS + k) * 3u;
        points_out[o] = pts[k].x;
        points_out[o + 1u] = pts[k].y;
        points_out[o + 2u] = pts[k].z;
    }
}
