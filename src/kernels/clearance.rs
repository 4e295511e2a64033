//! Launcher of `shaders/clearance.wgsl`: joint origins × wires → per-link distance to the
//! nearest wire, smallest margin and `f_ob`. CPU twin: [`crate::model::link_clearance`].

use super::{chunk_items, fk::POINTS, AsKernel, Batch, ComputeKernel, GpuWire};
use crate::gpu::GpuContext;
use crate::kernels::shader::{KernelSource, NO_WIRE_DISTANCE};
use crate::model::JOINTS;
use bytemuck::{Pod, Zeroable};

/// `ClearanceParams` of shaders/clearance.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct ClearanceParams {
    /// Configurations.
    pub n: u32,
    /// Wires.
    pub n_wires: u32,
    /// Padding.
    pub _pad: [u32; 2],
}

/// `ClearanceOut` of shaders/clearance.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuClearance {
    /// d^i per link (cm); `NO_WIRE_DISTANCE` without wires.
    pub distance: [f32; JOINTS],
    /// Smallest distance − threshold over links and wires.
    pub min_margin: f32,
    /// 1 collision-free, 0 collision.
    pub f_ob: u32,
}

impl GpuClearance {
    /// The distances with "no wire" as +∞ (as the model reports it).
    pub fn distances(&self) -> [f32; JOINTS] {
        self.distance.map(no_wire_to_inf)
    }

    /// The smallest margin with "no wire" as +∞.
    pub fn margin(&self) -> f32 {
        no_wire_to_inf(self.min_margin)
    }
}

/// Maps the kernels' "no wire" sentinel to +∞.
pub fn no_wire_to_inf(x: f32) -> f32 {
    if x == NO_WIRE_DISTANCE {
        f32::INFINITY
    } else {
        x
    }
}

/// The compiled `clearance` kernel.
pub struct ClearanceKernel {
    kernel: ComputeKernel,
}

impl ClearanceKernel {
    /// Compiles the kernel.
    pub fn new(ctx: &GpuContext) -> ClearanceKernel {
        ClearanceKernel {
            kernel: ComputeKernel::new(ctx, KernelSource::Clearance),
        }
    }

    /// Uploads one launch: `points` are p_0..p_6 per configuration.
    pub fn prepare(
        &self,
        ctx: &GpuContext,
        points: &[[[f32; 3]; POINTS]],
        wires: &[GpuWire],
    ) -> Batch {
        let n = points.len() as u32;
        let params = ClearanceParams {
            n,
            n_wires: wires.len() as u32,
            _pad: [0; 2],
        };
        let uniform = ctx.uniform_from("clearance params", &params);
        let input = ctx.storage_from("clearance points", points);
        let wire_buf = ctx.storage_from("clearance wires", wires);
        let words = points.len() * std::mem::size_of::<GpuClearance>() / 4;
        let output = ctx.poisoned_output("clearance out", words);
        let bind_group = self
            .kernel
            .bind(ctx, &[&uniform, &input, &wire_buf, &output]);
        Batch {
            bind_group,
            output_bytes: (words * 4) as u64,
            output,
            n,
            buffers: vec![uniform, input, wire_buf],
        }
    }

    /// Clearance of every configuration (chunked to the device's binding limit).
    pub fn run(
        &self,
        ctx: &GpuContext,
        points: &[[[f32; 3]; POINTS]],
        wires: &[GpuWire],
    ) -> Vec<GpuClearance> {
        let chunk = chunk_items(ctx, (POINTS * 3 * 4) as u64);
        let mut out = Vec::with_capacity(points.len());
        for part in points.chunks(chunk) {
            out.extend(
                self.prepare(ctx, part, wires)
                    .run::<GpuClearance>(ctx, &self.kernel),
            );
        }
        out
    }
}

impl AsKernel for ClearanceKernel {
    fn kernel(&self) -> &ComputeKernel {
        &self.kernel
    }
}
