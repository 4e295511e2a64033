// pso: the particle swarm of SPEC §4 on the device, a swarm per scenario, all swarms stepping
// together. Twin: src/pso/cpu.rs. One iteration is three dispatches with no host round trip:
//   move_particles (v ← w v + c1 r1 (pbest − x) + c2 r2 (gbest − x), clamped; x ← clamp(x + v)),
//   sextic_fitness (shaders/sextic_fitness.wgsl, reading x), update_bests (one thread a swarm).
// Particle i belongs to swarm i / population. Random factors: rand_unit(seed, t, i, 2d + k),
// t = iteration (0 = initialisation), k = 0 for r1 / the position, 1 for r2 / the velocity.

struct PsoParams {
    lo: array<vec4<f32>, 2>,
    hi: array<vec4<f32>, 2>,
    vmax: array<vec4<f32>, 2>,
    inertia: f32,
    c1: f32,
    c2: f32,
    population: u32,
    n_particles: u32,
    n_swarms: u32,
    seed_lo: u32,
    seed_hi: u32,
}

struct SwarmBest {
    x: array<f32, DIMS>,
    f: f32,
}

struct PsoState {
    iteration: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> params: PsoParams;
@group(0) @binding(1) var<storage, read_write> x: array<f32>;
@group(0) @binding(2) var<storage, read_write> v: array<f32>;
@group(0) @binding(3) var<storage, read_write> pbest_x: array<f32>;
@group(0) @binding(4) var<storage, read_write> pbest_f: array<f32>;
@group(0) @binding(5) var<storage, read_write> gbest: array<SwarmBest>;
@group(0) @binding(6) var<storage, read> fitness: array<FitnessOut>;
@group(0) @binding(7) var<storage, read_write> state: PsoState;

fn lo_of(d: u32) -> f32 {
    return params.lo[d / 4u][d % 4u];
}

fn hi_of(d: u32) -> f32 {
    return params.hi[d / 4u][d % 4u];
}

fn vmax_of(d: u32) -> f32 {
    return params.vmax[d / 4u][d % 4u];
}

fn unit(t: u32, i: u32, c: u32) -> f32 {
    return rand_unit(params.seed_lo, params.seed_hi, t, i, c);
}

// Uniform positions in the box, uniform velocities in ±vmax, bests unset.
@compute @workgroup_size(WORKGROUP_SIZE)
fn init_particles(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = item_index(gid, groups);
    if (i >= params.n_particles) {
        return;
    }
    for (var d = 0u; d < DIMS; d = d + 1u) {
        let k = i * DIMS + d;
        let lo = lo_of(d);
        let xi = lo + unit(0u, i, 2u * d) * (hi_of(d) - lo);
        x[k] = xi;
        v[k] = (2.0 * unit(0u, i, 2u * d + 1u) - 1.0) * vmax_of(d);
        pbest_x[k] = xi;
    }
    pbest_f[i] = UNSET_BEST;
    if (i < params.n_swarms) {
        gbest[i].f = UNSET_BEST;
        for (var d = 0u; d < DIMS; d = d + 1u) {
            gbest[i].x[d] = 0.0;
        }
    }
    if (i == 0u) {
        state.iteration = 0u;
    }
}

// Kennedy–Eberhart with inertia, per particle and dimension, then the velocity clamp and the
// position clamp to the box.
@compute @workgroup_size(WORKGROUP_SIZE)
fn move_particles(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = item_index(gid, groups);
    if (i >= params.n_particles) {
        return;
    }
    let s = i / params.population;
    let t = state.iteration;
    for (var d = 0u; d < DIMS; d = d + 1u) {
        let k = i * DIMS + d;
        let xi = x[k];
        let r1 = unit(t, i, 2u * d);
        let r2 = unit(t, i, 2u * d + 1u);
        let vm = vmax_of(d);
        let vi = clamp(
            params.inertia * v[k] + params.c1 * r1 * (pbest_x[k] - xi) + params.c2 * r2 * (gbest[s].x[d] - xi),
            -vm,
            vm,
        );
        v[k] = vi;
        x[k] = clamp(xi + vi, lo_of(d), hi_of(d));
    }
}

// One thread a swarm: personal bests from the latest fitness, then the swarm's best (the first
// particle wins ties), then the iteration counter.
@compute @workgroup_size(WORKGROUP_SIZE)
fn update_bests(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let s = item_index(gid, groups);
    if (s >= params.n_swarms) {
        return;
    }
    var best_f = UNSET_BEST;
    var best_i = s * params.population;
    for (var p = 0u; p < params.population; p = p + 1u) {
        let i = s * params.population + p;
        let f = fitness[i].f;
        if (f < pbest_f[i]) {
            pbest_f[i] = f;
            for (var d = 0u; d < DIMS; d = d + 1u) {
                pbest_x[i * DIMS + d] = x[i * DIMS + d];
            }
        }
        if (pbest_f[i] < best_f) {
            best_f = pbest_f[i];
            best_i = i;
        }
    }
    gbest[s].f = best_f;
    for (var d = 0u; d < DIMS; d = d + 1u) {
        gbest[s].x[d] = pbest_x[best_i * DIMS + d];
    }
    if (s == 0u) {
        state.iteration = state.iteration + 1u;
    }
}
