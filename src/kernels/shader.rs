//! Shader assembly: every kernel is `constants (from Rust) + shaders/common.wgsl + its file`.
//!
//! WGSL lives only in `shaders/`; the sizes and sentinels the shaders use are defined once, here
//! in Rust, and written into the source as `const` declarations.

use crate::model::Outcome;
use crate::model::{RewardKind, JOINTS};

/// Shared WGSL: the DH transform, segment distances, the sextic basis, the RNG.
pub const COMMON: &str = include_str!("../../shaders/common.wgsl");

/// Shared WGSL of the kernels that bind a `wires` array: link–wire clearance over a slice.
pub const WIRES: &str = include_str!("../../shaders/wires.wgsl");

/// The kernels, by the name they share with their launcher, CPU twin and test.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KernelSource {
    /// `shaders/fk.wgsl`.
    Fk,
    /// `shaders/clearance.wgsl`.
    Clearance,
    /// `shaders/sextic_fitness.wgsl`.
    SexticFitness,
    /// `shaders/segdist.wgsl`.
    Segdist,
    /// `shaders/pso.wgsl` (entry points `init_particles`, `move_particles`, `update_bests`).
    Pso,
    /// `shaders/env.wgsl` (entry point `main`: one step of every environment instance).
    Env,
}

impl KernelSource {
    /// Every kernel.
    pub const ALL: [KernelSource; 6] = [
        KernelSource::Env,
        KernelSource::Fk,
        KernelSource::Clearance,
        KernelSource::SexticFitness,
        KernelSource::Segdist,
        KernelSource::Pso,
    ];
}

impl KernelSource {
    /// The kernel's own WGSL.
    pub fn body(self) -> &'static str {
        match self {
            KernelSource::Fk => include_str!("../../shaders/fk.wgsl"),
            KernelSource::Clearance => include_str!("../../shaders/clearance.wgsl"),
            KernelSource::SexticFitness => include_str!("../../shaders/sextic_fitness.wgsl"),
            KernelSource::Segdist => include_str!("../../shaders/segdist.wgsl"),
            KernelSource::Pso => include_str!("../../shaders/pso.wgsl"),
            KernelSource::Env => include_str!("../../shaders/env.wgsl"),
        }
    }

    /// Whether the kernel binds `wires` and so includes shaders/wires.wgsl.
    pub fn uses_wires(self) -> bool {
        matches!(
            self,
            KernelSource::Clearance | KernelSource::SexticFitness | KernelSource::Env
        )
    }

    /// Its name.
    pub fn name(self) -> &'static str {
        match self {
            KernelSource::Fk => "fk",
            KernelSource::Clearance => "clearance",
            KernelSource::SexticFitness => "sextic_fitness",
            KernelSource::Segdist => "segdist",
            KernelSource::Pso => "pso",
            KernelSource::Env => "env",
        }
    }
}

/// Marks "no wire at all" in distance outputs; read back as +∞.
pub const NO_WIRE_DISTANCE: f32 = f32::MAX;

/// "Not yet set" for minimised quantities (personal and swarm bests before the first fitness).
pub const UNSET_BEST: f32 = f32::MAX;

/// The `const` block every shader starts with.
pub fn constants() -> String {
    format!(
        "const JOINTS: u32 = {JOINTS}u;\n\
         const POINTS: u32 = {points}u;\n\
         const DIMS: u32 = {dims}u;\n\
         const WORKGROUP_SIZE: u32 = {wg}u;\n\
         const NO_WIRE_DISTANCE: f32 = {nw:e};\n\
         const UNSET_BEST: f32 = {unset:e};\n\
         const OBS: u32 = {obs}u;\n\
         const WIRE_VECTORS: u32 = {wire_vectors}u;\n\
         const KIND_NONE: u32 = {k0}u;\n\
         const KIND_SUCCESS: u32 = {k1}u;\n\
         const KIND_OUT_OF_RANGE: u32 = {k2}u;\n\
         const KIND_COLLISION: u32 = {k3}u;\n\
         const OUTCOME_NONE: f32 = {o0:?};\n\
         const OUTCOME_SUCCESS: f32 = {o1:?};\n\
         const OUTCOME_COLLISION: f32 = {o2:?};\n\
         const OUTCOME_OUT_OF_RANGE: f32 = {o3:?};\n\
         const OUTCOME_TIMEOUT: f32 = {o4:?};\n\
         const SHIELD_SWEEPS: u32 = {sweeps}u;\n\
         const SHIELD_HALVINGS: u32 = {halvings}u;\n\
         const SHIELD_ALONG_COUNT: u32 = {along_n}u;\n\
         const SHIELD_ALONG: array<f32, {along_n}> = array<f32, {along_n}>({along});\n",
        points = JOINTS + 1,
        dims = crate::model::DIMS,
        wg = crate::gpu::WORKGROUP_SIZE,
        nw = NO_WIRE_DISTANCE,
        unset = UNSET_BEST,
        obs = crate::model::OBS,
        wire_vectors = crate::model::WIRE_VECTORS,
        k0 = RewardKind::None.code(),
        k1 = RewardKind::Success.code(),
        k2 = RewardKind::OutOfRange.code(),
        k3 = RewardKind::Collision.code(),
        o0 = Outcome::ONGOING_CODE,
        o1 = Outcome::Success.code(),
        o2 = Outcome::Collision.code(),
        o3 = Outcome::OutOfRange.code(),
        o4 = Outcome::Timeout.code(),
        sweeps = crate::model::shield::SWEEPS,
        halvings = crate::model::shield::HALVINGS,
        along_n = crate::model::shield::ALONG.len(),
        along = crate::model::shield::ALONG
            .map(|t| format!("{t:?}"))
            .join(", "),
    )
}

/// The full WGSL of a kernel: constants, shaders/common.wgsl, shaders/wires.wgsl (kernels that
/// bind wires), then the kernel's own file.
pub fn assemble(kernel: KernelSource) -> String {
    let wires = if kernel.uses_wires() { WIRES } else { "" };
    format!(
        "// psac kernel `{}`: generated constants, shared WGSL, then shaders/{}.wgsl\n{}\n{}\n{}\n{}",
        kernel.name(),
        kernel.name(),
        constants(),
        COMMON,
        wires,
        kernel.body()
    )
}
