//! Launcher of `shaders/fk.wgsl`: joint configurations → joint origins p_0..p_6.
//! CPU twin: [`crate::model::Robot::joint_points`].

use super::{chunk_items, AsKernel, Batch, ComputeKernel, GpuDhRow};
use crate::gpu::GpuContext;
use crate::kernels::shader::KernelSource;
use crate::model::{Robot, JOINTS};
use bytemuck::{Pod, Zeroable};

/// Points per configuration.
pub const POINTS: usize = JOINTS + 1;

/// `FkParams` of shaders/fk.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct FkParams {
    /// The DH table.
    pub dh: [GpuDhRow; JOINTS],
    /// Configurations in this launch.
    pub n: u32,
    /// Padding.
    pub _pad: [u32; 3],
}

/// The compiled `fk` kernel.
pub struct FkKernel {
    kernel: ComputeKernel,
}

impl FkKernel {
    /// Compiles the kernel.
    pub fn new(ctx: &GpuContext) -> FkKernel {
        FkKernel {
            kernel: ComputeKernel::new(ctx, KernelSource::Fk),
        }
    }

    /// Uploads one launch's worth of configurations (at most one chunk).
    pub fn prepare(&self, ctx: &GpuContext, robot: &Robot, q: &[[f32; JOINTS]]) -> Batch {
        let n = q.len() as u32;
        let params = FkParams {
            dh: GpuDhRow::table(robot),
            n,
            _pad: [0; 3],
        };
        let uniform = ctx.uniform_from("fk params", &params);
        let input = ctx.storage_from("fk q", q);
        let words = q.len() * POINTS * 3;
        let output = ctx.poisoned_output("fk points", words);
        let bind_group = self.kernel.bind(ctx, &[&uniform, &input, &output]);
        Batch {
            bind_group,
            output_bytes: (words * 4) as u64,
            output,
            n,
            buffers: vec![uniform, input],
        }
    }

    /// Joint origins of every configuration (chunked to the device's binding limit).
    pub fn run(
        &self,
        ctx: &GpuContext,
        robot: &Robot,
        q: &[[f32; JOINTS]],
    ) -> Vec<[[f32; 3]; POINTS]> {
        let chunk = chunk_items(ctx, (POINTS * 3 * 4) as u64);
        let mut out = Vec::with_capacity(q.len());
        for part in q.chunks(chunk) {
            let flat: Vec<f32> = self.prepare(ctx, robot, part).run(ctx, &self.kernel);
            out.extend(
                flat.chunks_exact(POINTS * 3)
                    .map(|c| std::array::from_fn(|k| [c[3 * k], c[3 * k + 1], c[3 * k + 2]])),
            );
        }
        out
    }
}

impl AsKernel for FkKernel {
    fn kernel(&self) -> &ComputeKernel {
        &self.kernel
    }
}
