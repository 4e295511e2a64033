//! Launcher of `shaders/segdist.wgsl`: pairs of segments → exact minimum distance.
//! CPU twin: [`crate::model::segment_distance`].

use super::{chunk_items, AsKernel, Batch, ComputeKernel};
use crate::gpu::GpuContext;
use crate::kernels::shader::KernelSource;
use bytemuck::{Pod, Zeroable};

/// One pair: `p1 → q1` and `p2 → q2`.
pub type SegmentPair = [[f32; 3]; 4];

/// `SegdistParams` of shaders/segdist.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct SegdistParams {
    /// Pairs.
    pub n: u32,
    /// Padding.
    pub _pad: [u32; 3],
}

/// The compiled `segdist` kernel.
pub struct SegdistKernel {
    kernel: ComputeKernel,
}

impl SegdistKernel {
    /// Compiles the kernel.
    pub fn new(ctx: &GpuContext) -> SegdistKernel {
        SegdistKernel {
            kernel: ComputeKernel::new(ctx, KernelSource::Segdist),
        }
    }

    /// Uploads one launch.
    pub fn prepare(&self, ctx: &GpuContext, pairs: &[SegmentPair]) -> Batch {
        let n = pairs.len() as u32;
        let uniform = ctx.uniform_from("segdist params", &SegdistParams { n, _pad: [0; 3] });
        let input = ctx.storage_from("segdist pairs", pairs);
        let output = ctx.poisoned_output("segdist out", pairs.len());
        let bind_group = self.kernel.bind(ctx, &[&uniform, &input, &output]);
        Batch {
            bind_group,
            output_bytes: (pairs.len() * 4) as u64,
            output,
            n,
            buffers: vec![uniform, input],
        }
    }

    /// Distance of every pair (chunked to the device's binding limit).
    pub fn run(&self, ctx: &GpuContext, pairs: &[SegmentPair]) -> Vec<f32> {
        let chunk = chunk_items(ctx, std::mem::size_of::<SegmentPair>() as u64);
        let mut out = Vec::with_capacity(pairs.len());
        for part in pairs.chunks(chunk) {
            out.extend(self.prepare(ctx, part).run::<f32>(ctx, &self.kernel));
        }
        out
    }
}

impl AsKernel for SegdistKernel {
    fn kernel(&self) -> &ComputeKernel {
        &self.kernel
    }
}
