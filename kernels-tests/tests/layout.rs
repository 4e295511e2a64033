//! Host structs (`#[repr(C)]`, bytemuck) have exactly the size and member offsets of the WGSL
//! structs they mirror, as naga lays the assembled shaders out.

use psac::kernels::clearance::{ClearanceParams, GpuClearance};
use psac::kernels::fk::FkParams;
use psac::kernels::sextic_fitness::{GpuFitnessOut, GpuFitnessParams, GpuScenario};
use psac::kernels::shader::{assemble, KernelSource};
use psac::kernels::{GpuDhRow, GpuWire};
use std::mem::{offset_of, size_of};

/// (size, [(member, offset)]) of the WGSL struct `name` in `kernel`.
fn wgsl_layout(kernel: KernelSource, name: &str) -> (u32, Vec<(String, u32)>) {
    let module = naga::front::wgsl::parse_str(&assemble(kernel))
        .unwrap_or_else(|e| panic!("{kernel:?}: {e}"));
    let (_, ty) = module
        .types
        .iter()
        .find(|(_, t)| t.name.as_deref() == Some(name))
        .unwrap_or_else(|| panic!("{name} not in {kernel:?}"));
    match &ty.inner {
        naga::TypeInner::Struct { members, span } => (
            *span,
            members
                .iter()
                .map(|m| (m.name.clone().unwrap(), m.offset))
                .collect(),
        ),
        other => panic!("{name} is not a struct: {other:?}"),
    }
}

fn check(kernel: KernelSource, name: &str, size: usize, offsets: &[(&str, usize)]) {
    let (span, members) = wgsl_layout(kernel, name);
    assert_eq!(
        span as usize, size,
        "{name}: WGSL size {span}, host size {size}"
    );
    let names: Vec<&str> = members.iter().map(|(n, _)| n.as_str()).collect();
    let host: Vec<&str> = offsets.iter().map(|(n, _)| *n).collect();
    assert_eq!(names, host, "{name}: member names");
    for ((n, o), (_, h)) in members.iter().zip(offsets) {
        assert_eq!(
            *o as usize, *h,
            "{name}.{n}: WGSL offset {o}, host offset {h}"
        );
    }
}

#[test]
fn common_structs_match() {
    // DhRow, Wire and FitnessOut live in common.wgsl: every kernel carries them.
    for k in KernelSource::ALL {
        check(
            k,
            "FitnessOut",
            size_of::<GpuFitnessOut>(),
            &[
                ("dtheta", offset_of!(GpuFitnessOut, dtheta)),
                ("sum_dtheta", offset_of!(GpuFitnessOut, sum_dtheta)),
                ("path_length", offset_of!(GpuFitnessOut, path_length)),
                ("f", offset_of!(GpuFitnessOut, f)),
                ("min_clearance", offset_of!(GpuFitnessOut, min_clearance)),
                ("f_ob", offset_of!(GpuFitnessOut, f_ob)),
                ("_pad", offset_of!(GpuFitnessOut, _pad)),
            ],
        );
        check(
            k,
            "DhRow",
            size_of::<GpuDhRow>(),
            &[
                ("sin_alpha", offset_of!(GpuDhRow, sin_alpha)),
                ("cos_alpha", offset_of!(GpuDhRow, cos_alpha)),
                ("a", offset_of!(GpuDhRow, a)),
                ("d", offset_of!(GpuDhRow, d)),
                ("offset", offset_of!(GpuDhRow, offset)),
                ("_pad0", offset_of!(GpuDhRow, _pad)),
                ("_pad1", offset_of!(GpuDhRow, _pad) + 4),
                ("_pad2", offset_of!(GpuDhRow, _pad) + 8),
            ],
        );
        check(
            k,
            "Wire",
            size_of::<GpuWire>(),
            &[
                ("p", offset_of!(GpuWire, p)),
                ("threshold", offset_of!(GpuWire, threshold)),
                ("q", offset_of!(GpuWire, q)),
                ("_pad", offset_of!(GpuWire, _pad)),
            ],
        );
    }
}

#[test]
fn fk_structs_match() {
    check(
        KernelSource::Fk,
        "FkParams",
        size_of::<FkParams>(),
        &[
            ("dh", offset_of!(FkParams, dh)),
            ("n", offset_of!(FkParams, n)),
            ("_pad0", offset_of!(FkParams, _pad)),
            ("_pad1", offset_of!(FkParams, _pad) + 4),
            ("_pad2", offset_of!(FkParams, _pad) + 8),
        ],
    );
}

#[test]
fn clearance_structs_match() {
    check(
        KernelSource::Clearance,
        "ClearanceParams",
        size_of::<ClearanceParams>(),
        &[
            ("n", offset_of!(ClearanceParams, n)),
            ("n_wires", offset_of!(ClearanceParams, n_wires)),
            ("_pad0", offset_of!(ClearanceParams, _pad)),
            ("_pad1", offset_of!(ClearanceParams, _pad) + 4),
        ],
    );
    check(
        KernelSource::Clearance,
        "ClearanceOut",
        size_of::<GpuClearance>(),
        &[
            ("distance", offset_of!(GpuClearance, distance)),
            ("min_margin", offset_of!(GpuClearance, min_margin)),
            ("f_ob", offset_of!(GpuClearance, f_ob)),
        ],
    );
}

#[test]
fn sextic_fitness_structs_match() {
    let k = KernelSource::SexticFitness;
    check(
        k,
        "FitnessParams",
        size_of::<GpuFitnessParams>(),
        &[
            ("dh", offset_of!(GpuFitnessParams, dh)),
            ("n", offset_of!(GpuFitnessParams, n)),
            ("samples", offset_of!(GpuFitnessParams, samples)),
            ("eta1", offset_of!(GpuFitnessParams, eta1)),
            ("eta2", offset_of!(GpuFitnessParams, eta2)),
            ("penalty", offset_of!(GpuFitnessParams, penalty)),
            ("_pad0", offset_of!(GpuFitnessParams, _pad)),
            ("_pad1", offset_of!(GpuFitnessParams, _pad) + 4),
            ("_pad2", offset_of!(GpuFitnessParams, _pad) + 8),
        ],
    );
    check(
        k,
        "Scenario",
        size_of::<GpuScenario>(),
        &[
            ("start", offset_of!(GpuScenario, start)),
            ("goal", offset_of!(GpuScenario, goal)),
            ("start_velocity", offset_of!(GpuScenario, start_velocity)),
            (
                "start_acceleration",
                offset_of!(GpuScenario, start_acceleration),
            ),
            ("goal_velocity", offset_of!(GpuScenario, goal_velocity)),
            (
                "goal_acceleration",
                offset_of!(GpuScenario, goal_acceleration),
            ),
            ("wire_offset", offset_of!(GpuScenario, wire_offset)),
            ("wire_count", offset_of!(GpuScenario, wire_count)),
        ],
    );
}

#[test]
fn segdist_structs_match() {
    use psac::kernels::segdist::SegdistParams;
    check(
        KernelSource::Segdist,
        "SegdistParams",
        size_of::<SegdistParams>(),
        &[
            ("n", offset_of!(SegdistParams, n)),
            ("mode", offset_of!(SegdistParams, mode)),
            ("_pad1", offset_of!(SegdistParams, _pad)),
            ("_pad2", offset_of!(SegdistParams, _pad) + 4),
        ],
    );
}

#[test]
fn pso_structs_match() {
    use psac::pso::gpu::{GpuPsoParams, GpuPsoState, GpuSwarmBest};
    let k = KernelSource::Pso;
    check(
        k,
        "PsoParams",
        size_of::<GpuPsoParams>(),
        &[
            ("lo", offset_of!(GpuPsoParams, lo)),
            ("hi", offset_of!(GpuPsoParams, hi)),
            ("vmax", offset_of!(GpuPsoParams, vmax)),
            ("inertia", offset_of!(GpuPsoParams, inertia)),
            ("c1", offset_of!(GpuPsoParams, c1)),
            ("c2", offset_of!(GpuPsoParams, c2)),
            ("population", offset_of!(GpuPsoParams, population)),
            ("n_particles", offset_of!(GpuPsoParams, n_particles)),
            ("n_swarms", offset_of!(GpuPsoParams, n_swarms)),
            ("seed_lo", offset_of!(GpuPsoParams, seed_lo)),
            ("seed_hi", offset_of!(GpuPsoParams, seed_hi)),
        ],
    );
    check(
        k,
        "SwarmBest",
        size_of::<GpuSwarmBest>(),
        &[
            ("x", offset_of!(GpuSwarmBest, x)),
            ("f", offset_of!(GpuSwarmBest, f)),
        ],
    );
    check(
        k,
        "PsoState",
        size_of::<GpuPsoState>(),
        &[
            ("iteration", offset_of!(GpuPsoState, iteration)),
            ("_pad0", offset_of!(GpuPsoState, _pad)),
            ("_pad1", offset_of!(GpuPsoState, _pad) + 4),
            ("_pad2", offset_of!(GpuPsoState, _pad) + 8),
        ],
    );
}

/// The counter-based RNG gives the same words in WGSL as in Rust: the device swarm's first
/// positions are `lo + u·(hi − lo)` with u from `rand_unit`, so compare them to the Rust stream.
#[test]
fn rng_is_the_same_on_the_device() {
    use psac::config::Config;
    use psac::pso::gpu::GpuSwarms;
    use psac::pso::{PsoSpec, Swarms};
    let c = Config::load(
        None,
        &["pso.population=1000".into(), "run.seed=123456789012".into()],
    )
    .unwrap();
    let spec = PsoSpec::from_config(&c);
    let ctx = kernels_tests::ctx();
    let mut swarm = GpuSwarms::new(ctx, &spec, &[c.fitness_params()]).unwrap();
    swarm.init();
    for (i, x) in swarm.positions().iter().enumerate() {
        for (d, &xd) in x.iter().enumerate() {
            let u = psac::pso::rng::rand_unit(spec.seed, 0, i as u32, 2 * d as u32);
            let range = spec.hi[d] - spec.lo[d];
            let want = spec.lo[d] + u * range;
            assert!(
                (xd - want).abs() <= 1e-6 * range,
                "particle {i} dim {d}: {xd} vs {want}"
            );
        }
    }
}

#[test]
fn env_structs_match() {
    use psac::env::gpu::{GpuEnvParams, GpuEnvScenario, GpuEpisodeState, GpuStepOut};
    let k = KernelSource::Env;
    check(
        k,
        "EnvParams",
        size_of::<GpuEnvParams>(),
        &[
            ("dh", offset_of!(GpuEnvParams, dh)),
            ("q_min", offset_of!(GpuEnvParams, q_min)),
            ("q_max", offset_of!(GpuEnvParams, q_max)),
            ("n", offset_of!(GpuEnvParams, n)),
            ("max_steps", offset_of!(GpuEnvParams, max_steps)),
            ("scenario_count", offset_of!(GpuEnvParams, scenario_count)),
            ("scenario_stride", offset_of!(GpuEnvParams, scenario_stride)),
            ("step_size", offset_of!(GpuEnvParams, step_size)),
            ("action_limit", offset_of!(GpuEnvParams, action_limit)),
            (
                "success_tolerance",
                offset_of!(GpuEnvParams, success_tolerance),
            ),
            ("distance_cap", offset_of!(GpuEnvParams, distance_cap)),
            ("reward_success", offset_of!(GpuEnvParams, reward_success)),
            (
                "reward_out_of_range",
                offset_of!(GpuEnvParams, reward_out_of_range),
            ),
            (
                "reward_collision",
                offset_of!(GpuEnvParams, reward_collision),
            ),
            (
                "reward_no_progress",
                offset_of!(GpuEnvParams, reward_no_progress),
            ),
            ("guide_gain", offset_of!(GpuEnvParams, guide_gain)),
            ("guide_clip_min", offset_of!(GpuEnvParams, guide_clip_min)),
            ("guide_clip_max", offset_of!(GpuEnvParams, guide_clip_max)),
            ("obs_width", offset_of!(GpuEnvParams, obs_width)),
            (
                "proximity_penalty",
                offset_of!(GpuEnvParams, proximity_penalty),
            ),
            ("proximity_range", offset_of!(GpuEnvParams, proximity_range)),
            ("shield_margin", offset_of!(GpuEnvParams, shield_margin)),
            ("shield_all", offset_of!(GpuEnvParams, shield_all)),
            ("shield_penalty", offset_of!(GpuEnvParams, shield_penalty)),
            ("_pad1", offset_of!(GpuEnvParams, _pad1)),
            ("_pad2", offset_of!(GpuEnvParams, _pad2)),
            ("_pad3", offset_of!(GpuEnvParams, _pad3)),
        ],
    );
    check(
        k,
        "EnvScenario",
        size_of::<GpuEnvScenario>(),
        &[
            ("start", offset_of!(GpuEnvScenario, start)),
            ("goal", offset_of!(GpuEnvScenario, goal)),
            ("start_distance", offset_of!(GpuEnvScenario, start_distance)),
            ("start_vectors", offset_of!(GpuEnvScenario, start_vectors)),
            ("start_gradient", offset_of!(GpuEnvScenario, start_gradient)),
            ("wire_offset", offset_of!(GpuEnvScenario, wire_offset)),
            ("wire_count", offset_of!(GpuEnvScenario, wire_count)),
        ],
    );
    check(
        k,
        "EpisodeState",
        size_of::<GpuEpisodeState>(),
        &[
            ("steps", offset_of!(GpuEpisodeState, steps)),
            ("ret", offset_of!(GpuEpisodeState, ret)),
        ],
    );
    check(
        k,
        "StepOut",
        size_of::<GpuStepOut>(),
        &[
            ("reward", offset_of!(GpuStepOut, reward)),
            ("kind", offset_of!(GpuStepOut, kind)),
            ("terminated", offset_of!(GpuStepOut, terminated)),
            ("truncated", offset_of!(GpuStepOut, truncated)),
            ("episode_return", offset_of!(GpuStepOut, episode_return)),
            ("episode_length", offset_of!(GpuStepOut, episode_length)),
            ("terminal", offset_of!(GpuStepOut, terminal)),
            ("outcome", offset_of!(GpuStepOut, outcome)),
        ],
    );
}

#[test]
fn constants_come_from_rust() {
    let src = assemble(KernelSource::Fk);
    assert!(src.contains(&format!(
        "const WORKGROUP_SIZE: u32 = {}u;",
        psac::gpu::WORKGROUP_SIZE
    )));
    assert!(src.contains(&format!("const JOINTS: u32 = {}u;", psac::model::JOINTS)));
    // No shader file defines these itself.
    let bodies = KernelSource::ALL.map(|k| k.body());
    for body in bodies.iter().chain([
        &psac::kernels::shader::COMMON,
        &psac::kernels::shader::WIRES,
    ]) {
        for name in [
            "const JOINTS",
            "const POINTS",
            "const DIMS",
            "const OBS",
            "const WIRE_VECTORS",
            "const WORKGROUP_SIZE",
            "const NO_WIRE_DISTANCE",
            "const UNSET_BEST",
            "const KIND_",
        ] {
            assert!(!body.contains(name), "{name} is defined in a shader file");
        }
    }
}
