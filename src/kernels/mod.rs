//! Host side of the WGSL kernels: `#[repr(C)]` mirrors of the shader structs, pipelines, bind
//! groups and launches. Each kernel has the name of its shader (`shaders/<name>.wgsl`), its CPU
//! twin in `src/model/` and its test in `kernels-tests/tests/<name>.rs`. The two kernels that
//! hold state live in the room of what they implement: the env's (`shaders/env.wgsl`) in
//! `crate::env::gpu`, the swarm's (`shaders/pso.wgsl`) in `crate::pso::gpu`.
//!
//! Each launcher offers `run` (upload, one dispatch per chunk, read back) for convenience and
//! tests, and `prepare` + `encode` for callers that keep the data on the device. Inputs larger
//! than one storage binding (128 MiB on lavapipe) are split into chunks.

pub mod clearance;
pub mod cpu;
pub mod fk;
pub mod segdist;
pub mod sextic_fitness;
pub mod shader;

pub use clearance::ClearanceKernel;
pub use fk::FkKernel;
pub use segdist::SegdistKernel;
pub use sextic_fitness::SexticFitnessKernel;

use crate::gpu::{dispatch_size, GpuContext, WORKGROUP_SIZE};
use crate::model::{Robot, Wire, JOINTS};
use bytemuck::{Pod, Zeroable};
use shader::KernelSource;

/// `DhRow` of shaders/common.wgsl: one DH row, sin/cos of the twist computed in float64.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuDhRow {
    /// sin α.
    pub sin_alpha: f32,
    /// cos α.
    pub cos_alpha: f32,
    /// a (cm).
    pub a: f32,
    /// d (cm).
    pub d: f32,
    /// Joint offset (rad).
    pub offset: f32,
    /// Padding to the 16-byte uniform stride.
    pub _pad: [f32; 3],
}

impl GpuDhRow {
    /// The robot's table in kernel form.
    pub fn table(robot: &Robot) -> [GpuDhRow; JOINTS] {
        robot.dh.map(|r| GpuDhRow {
            sin_alpha: r.alpha.sin() as f32,
            cos_alpha: r.alpha.cos() as f32,
            a: r.a as f32,
            d: r.d as f32,
            offset: r.offset as f32,
            _pad: [0.0; 3],
        })
    }
}

/// `Wire` of shaders/common.wgsl: end points and the threshold r_L + r_O + r_safe.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuWire {
    /// One end (cm).
    pub p: [f32; 3],
    /// r_L + r_O + r_safe (cm), summed in float64.
    pub threshold: f32,
    /// The other end (cm).
    pub q: [f32; 3],
    /// Padding.
    pub _pad: f32,
}

impl GpuWire {
    /// A wire with its collision threshold for links of radius `link_radius` and margin `safety`.
    pub fn new(w: &Wire, link_radius: f64, safety: f64) -> GpuWire {
        GpuWire {
            p: w.from.map(|x| x as f32),
            threshold: (link_radius + w.radius + safety) as f32,
            q: w.to.map(|x| x as f32),
            _pad: 0.0,
        }
    }
}

/// A compiled kernel: its pipeline and bind-group layout (group 0, bindings in order).
pub struct ComputeKernel {
    pipeline: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
    source: KernelSource,
}

impl ComputeKernel {
    /// Assembles and compiles `source` on the context's device (entry point `main`).
    pub fn new(ctx: &GpuContext, source: KernelSource) -> ComputeKernel {
        Self::with_entry(ctx, source, "main")
    }

    /// Assembles and compiles one entry point of `source`.
    pub fn with_entry(ctx: &GpuContext, source: KernelSource, entry: &str) -> ComputeKernel {
        let module = ctx
            .device
            .create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(source.name()),
                source: wgpu::ShaderSource::Wgsl(shader::assemble(source).into()),
            });
        let pipeline = ctx
            .device
            .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: None,
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            });
        let layout = pipeline.get_bind_group_layout(0);
        ComputeKernel {
            pipeline,
            layout,
            source,
        }
    }

    /// Binds `buffers` to bindings 0, 1, 2, ... of group 0.
    pub fn bind(&self, ctx: &GpuContext, buffers: &[&wgpu::Buffer]) -> wgpu::BindGroup {
        let numbered: Vec<(u32, &wgpu::Buffer)> = buffers
            .iter()
            .enumerate()
            .map(|(i, b)| (i as u32, *b))
            .collect();
        self.bind_at(ctx, &numbered)
    }

    /// Binds each buffer to the binding number beside it (an entry point's layout holds only
    /// the bindings it uses).
    pub fn bind_at(&self, ctx: &GpuContext, buffers: &[(u32, &wgpu::Buffer)]) -> wgpu::BindGroup {
        let entries: Vec<wgpu::BindGroupEntry> = buffers
            .iter()
            .map(|(i, b)| wgpu::BindGroupEntry {
                binding: *i,
                resource: b.as_entire_binding(),
            })
            .collect();
        ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(self.source.name()),
            layout: &self.layout,
            entries: &entries,
        })
    }

    /// Records one dispatch over `n` items.
    pub fn encode(&self, enc: &mut wgpu::CommandEncoder, bind_group: &wgpu::BindGroup, n: u32) {
        let (x, y) = dispatch_size(n);
        let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some(self.source.name()),
            timestamp_writes: None,
        });
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, bind_group, &[]);
        pass.dispatch_workgroups(x, y, 1);
    }
}

/// A launcher that owns a compiled kernel.
pub trait AsKernel {
    /// The compiled kernel.
    fn kernel(&self) -> &ComputeKernel;
}

/// Inputs and outputs of one launch, resident on the device.
pub struct Batch {
    /// The bind group of all buffers.
    pub bind_group: wgpu::BindGroup,
    /// The output buffer (poisoned with NaN before the launch).
    pub output: wgpu::Buffer,
    /// Bytes of meaningful output.
    pub output_bytes: u64,
    /// Items.
    pub n: u32,
    /// The buffers, kept alive with the bind group.
    pub buffers: Vec<wgpu::Buffer>,
}

impl Batch {
    /// Submits the launch alone (no read-back).
    pub fn submit(&self, ctx: &GpuContext, kernel: &ComputeKernel) -> wgpu::SubmissionIndex {
        let mut enc = ctx.device.create_command_encoder(&Default::default());
        kernel.encode(&mut enc, &self.bind_group, self.n);
        ctx.queue.submit([enc.finish()])
    }

    /// Submits the launch of `kernel` (anything that exposes its compiled kernel).
    pub fn submit_kernel(&self, ctx: &GpuContext, kernel: &impl AsKernel) -> wgpu::SubmissionIndex {
        self.submit(ctx, kernel.kernel())
    }

    /// Submits the launch and reads the output back.
    pub fn run<T: Pod>(&self, ctx: &GpuContext, kernel: &ComputeKernel) -> Vec<T> {
        self.submit(ctx, kernel);
        ctx.read_back(&self.output, self.output_bytes)
    }
}

/// Items per launch so that no binding exceeds the device's limit: `bytes_per_item` is the
/// largest per-item footprint among the kernel's bindings. A multiple of the workgroup size.
pub fn chunk_items(ctx: &GpuContext, bytes_per_item: u64) -> usize {
    let per = (ctx.max_binding() / bytes_per_item.max(1)) as usize;
    let per = per.min(u32::MAX as usize / 2);
    (per / WORKGROUP_SIZE as usize * WORKGROUP_SIZE as usize).max(WORKGROUP_SIZE as usize)
}
