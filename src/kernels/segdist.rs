//! Launcher of `shaders/segdist.wgsl`: pairs of segments → exact minimum distance, or the
//! shortest vector between them (the extended observation's). CPU twins:
//! [`crate::model::segment_distance`], [`crate::model::segment_vector`].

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
    /// What is written: [`SegdistParams::DISTANCE`] or [`SegdistParams::VECTOR`].
    pub mode: u32,
    /// Padding.
    pub _pad: [u32; 2],
}

impl SegdistParams {
    /// One float per pair: the distance.
    pub const DISTANCE: u32 = 0;
    /// Three floats per pair: the shortest vector from the first segment to the second.
    pub const VECTOR: u32 = 1;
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

    /// Uploads one launch of distances.
    pub fn prepare(&self, ctx: &GpuContext, pairs: &[SegmentPair]) -> Batch {
        self.prepare_mode(ctx, pairs, SegdistParams::DISTANCE)
    }

    fn prepare_mode(&self, ctx: &GpuContext, pairs: &[SegmentPair], mode: u32) -> Batch {
        let n = pairs.len() as u32;
        let params = SegdistParams {
            n,
            mode,
            _pad: [0; 2],
        };
        let per = if mode == SegdistParams::VECTOR { 3 } else { 1 };
        let uniform = ctx.uniform_from("segdist params", &params);
        let input = ctx.storage_from("segdist pairs", pairs);
        let output = ctx.poisoned_output("segdist out", pairs.len() * per);
        let bind_group = self.kernel.bind(ctx, &[&uniform, &input, &output]);
        Batch {
            bind_group,
            output_bytes: (pairs.len() * per * 4) as u64,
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

    /// The shortest vector from the first segment of every pair to the second (chunked to
    /// the device's binding limit).
    pub fn run_vectors(&self, ctx: &GpuContext, pairs: &[SegmentPair]) -> Vec<[f32; 3]> {
        let chunk = chunk_items(ctx, std::mem::size_of::<SegmentPair>() as u64);
        let mut out = Vec::with_capacity(pairs.len());
        for part in pairs.chunks(chunk) {
            let b = self.prepare_mode(ctx, part, SegdistParams::VECTOR);
            out.extend(b.run::<[f32; 3]>(ctx, &self.kernel));
        }
        out
    }
}

impl AsKernel for SegdistKernel {
    fn kernel(&self) -> &ComputeKernel {
        &self.kernel
    }
}
