//! Shader assembly: every kernel is `constants (from Rust) + shaders/common.wgsl + its file`.
//!
//! WGSL lives only in `shaders/`; the sizes and sentinels the shaders use are defined once, here
//! in Rust, and written into the source as `const` declarations.

use crate::model::JOINTS;

/// Shared WGSL: the DH transform, segment distances, the sextic basis.
pub const COMMON: &str = include_str!("../../shaders/common.wgsl");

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
}

impl KernelSource {
    /// Every kernel.
    pub const ALL: [KernelSource; 5] = [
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
        }
    }

    /// Its name.
    pub fn name(self) -> &'static str {
        match self {
            KernelSource::Fk => "fk",
            KernelSource::Clearance => "clearance",
            KernelSource::SexticFitness => "sextic_fitness",
            KernelSource::Segdist => "segdist",
            KernelSource::Pso => "pso",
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
         const UNSET_BEST: f32 = {unset:e};\n",
        points = JOINTS + 1,
        dims = JOINTS + 1,
        wg = super::WORKGROUP_SIZE,
        nw = NO_WIRE_DISTANCE,
        unset = UNSET_BEST,
    )
}

/// The full WGSL of a kernel.
pub fn assemble(kernel: KernelSource) -> String {
    format!(
        "// psac kernel `{}`: generated constants, then shaders/common.wgsl, then shaders/{}.wgsl\n{}\n{}\n{}",
        kernel.name(),
        kernel.name(),
        constants(),
        COMMON,
        kernel.body()
    )
}
