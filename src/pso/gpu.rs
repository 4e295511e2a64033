//! Launcher of `shaders/pso.wgsl`: the swarms' state lives on the device and an iteration is
//! three dispatches (move, `sextic_fitness`, bests) with no host round trip; only the swarm
//! bests are read back, when the driver asks. CPU twin: [`crate::pso::cpu::CpuSwarms`].

use crate::error::InputError;
use crate::gpu::GpuContext;
use crate::kernels::sextic_fitness::{GpuFitnessOut, ScenarioSet, SexticFitnessKernel};
use crate::kernels::shader::KernelSource;
use crate::kernels::{AsKernel, ComputeKernel};
use crate::model::FitnessParams;
use crate::model::DIMS;
use crate::pso::{PsoSpec, SwarmBest, Swarms};
use bytemuck::{Pod, Zeroable};
use wgpu::util::DeviceExt;

/// `PsoParams` of shaders/pso.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct GpuPsoParams {
    /// Lower bounds, 7 used of 8.
    pub lo: [f32; 8],
    /// Upper bounds.
    pub hi: [f32; 8],
    /// Velocity limits.
    pub vmax: [f32; 8],
    /// w.
    pub inertia: f32,
    /// c1.
    pub c1: f32,
    /// c2.
    pub c2: f32,
    /// Particles per swarm.
    pub population: u32,
    /// All particles.
    pub n_particles: u32,
    /// Swarms.
    pub n_swarms: u32,
    /// Seed, low word.
    pub seed_lo: u32,
    /// Seed, high word.
    pub seed_hi: u32,
}

/// `SwarmBest` of shaders/pso.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct GpuSwarmBest {
    /// Position.
    pub x: [f32; DIMS],
    /// Fitness.
    pub f: f32,
}

/// `PsoState` of shaders/pso.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct GpuPsoState {
    /// Iterations completed (0 during initialisation).
    pub iteration: u32,
    /// Padding.
    pub _pad: [u32; 3],
}

/// Swarms on the device.
pub struct GpuSwarms<'a> {
    ctx: &'a GpuContext,
    n_particles: u32,
    n_swarms: u32,
    init: ComputeKernel,
    mover: ComputeKernel,
    bests: ComputeKernel,
    fitness: SexticFitnessKernel,
    init_bg: wgpu::BindGroup,
    move_bg: wgpu::BindGroup,
    bests_bg: wgpu::BindGroup,
    fitness_bg: wgpu::BindGroup,
    x: wgpu::Buffer,
    pbest_f: wgpu::Buffer,
    gbest: wgpu::Buffer,
    _keep: Vec<wgpu::Buffer>,
}

fn pad8(a: &[f32; DIMS]) -> [f32; 8] {
    std::array::from_fn(|d| if d < DIMS { a[d] } else { 0.0 })
}

/// The particles of `swarms` swarms, when their fitness results fit one storage binding.
fn fits(ctx: &GpuContext, spec: &PsoSpec, swarms: usize) -> Result<usize, InputError> {
    let n = spec.population * swarms;
    let bytes = (n * std::mem::size_of::<GpuFitnessOut>()) as u64;
    if bytes > ctx.max_binding() {
        return Err(InputError::about(
            format!(
                "{} swarms × pso.population {} = {n} particles",
                swarms, spec.population
            ),
            format!(
                "their fitness results need {bytes} bytes, more than this device's {}-byte \
                 storage binding; use fewer scenarios or particles per run",
                ctx.max_binding()
            ),
        ));
    }
    Ok(n)
}

impl GpuPsoParams {
    /// The kernels' parameters for `swarms` swarms of `spec`, `n` particles in all.
    fn of(spec: &PsoSpec, n: usize, swarms: usize) -> GpuPsoParams {
        GpuPsoParams {
            lo: pad8(&spec.lo),
            hi: pad8(&spec.hi),
            vmax: pad8(&spec.vmax),
            inertia: spec.inertia,
            c1: spec.c1,
            c2: spec.c2,
            population: spec.population as u32,
            n_particles: n as u32,
            n_swarms: swarms as u32,
            seed_lo: spec.seed as u32,
            seed_hi: (spec.seed >> 32) as u32,
        }
    }
}

impl<'a> GpuSwarms<'a> {
    /// One swarm per scenario (fitness parameters as the swarms should see them).
    pub fn new(
        ctx: &'a GpuContext,
        spec: &PsoSpec,
        scenarios: &[FitnessParams],
    ) -> Result<GpuSwarms<'a>, InputError> {
        let set = ScenarioSet::new(scenarios).map_err(|m| InputError::about("scenarios", m))?;
        let n = fits(ctx, spec, scenarios.len())?;
        let params = GpuPsoParams::of(spec, n, scenarios.len());
        let words = n * DIMS;
        let uniform = ctx.uniform_from("pso params", &params);
        let x = ctx.poisoned_output("pso x", words);
        let v = ctx.poisoned_output("pso v", words);
        let pbest_x = ctx.poisoned_output("pso pbest x", words);
        let pbest_f = ctx.poisoned_output("pso pbest f", n);
        let gbest = ctx.poisoned_output("pso gbest", scenarios.len() * DIMS + scenarios.len());
        let fit_out =
            ctx.poisoned_output("pso fitness", n * std::mem::size_of::<GpuFitnessOut>() / 4);
        let state = ctx
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("pso state"),
                contents: bytemuck::bytes_of(&GpuPsoState {
                    iteration: 0,
                    _pad: [0; 3],
                }),
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            });
        let scenario_of: Vec<u32> = (0..n).map(|i| (i / spec.population) as u32).collect();
        let fit_params = ctx.uniform_from(
            "pso fitness params",
            &crate::kernels::sextic_fitness::GpuFitnessParams {
                n: n as u32,
                ..set.params
            },
        );
        let idx = ctx.storage_from("pso scenario index", &scenario_of);
        let sc = ctx.storage_from("pso scenarios", &set.scenarios);
        let wires = ctx.storage_from("pso wires", &set.wires);

        let init = ComputeKernel::with_entry(ctx, KernelSource::Pso, "init_particles");
        let mover = ComputeKernel::with_entry(ctx, KernelSource::Pso, "move_particles");
        let bests = ComputeKernel::with_entry(ctx, KernelSource::Pso, "update_bests");
        let fitness = SexticFitnessKernel::new(ctx);
        let init_bg = init.bind_at(
            ctx,
            &[
                (0, &uniform),
                (1, &x),
                (2, &v),
                (3, &pbest_x),
                (4, &pbest_f),
                (5, &gbest),
                (7, &state),
            ],
        );
        let move_bg = mover.bind_at(
            ctx,
            &[
                (0, &uniform),
                (1, &x),
                (2, &v),
                (3, &pbest_x),
                (5, &gbest),
                (7, &state),
            ],
        );
        let bests_bg = bests.bind_at(
            ctx,
            &[
                (0, &uniform),
                (1, &x),
                (3, &pbest_x),
                (4, &pbest_f),
                (5, &gbest),
                (6, &fit_out),
                (7, &state),
            ],
        );
        let fitness_bg = fitness
            .kernel()
            .bind(ctx, &[&fit_params, &x, &idx, &sc, &wires, &fit_out]);
        Ok(GpuSwarms {
            ctx,
            n_particles: n as u32,
            n_swarms: scenarios.len() as u32,
            init,
            mover,
            bests,
            fitness,
            init_bg,
            move_bg,
            bests_bg,
            fitness_bg,
            x,
            pbest_f,
            gbest,
            _keep: vec![
                uniform, v, pbest_x, fit_out, state, fit_params, idx, sc, wires,
            ],
        })
    }

    fn encode_evaluate_and_bests(&self, enc: &mut wgpu::CommandEncoder) {
        self.fitness
            .kernel()
            .encode(enc, &self.fitness_bg, self.n_particles);
        self.bests.encode(enc, &self.bests_bg, self.n_swarms);
    }
}

impl Swarms for GpuSwarms<'_> {
    fn swarms(&self) -> usize {
        self.n_swarms as usize
    }

    fn init(&mut self) {
        let mut enc = self.ctx.device.create_command_encoder(&Default::default());
        self.init.encode(&mut enc, &self.init_bg, self.n_particles);
        self.encode_evaluate_and_bests(&mut enc);
        self.ctx.queue.submit([enc.finish()]);
    }

    fn step(&mut self, iterations: usize) {
        // Submit in slices so that one command buffer never grows without bound.
        let mut left = iterations;
        while left > 0 {
            let n = left.min(16);
            let mut enc = self.ctx.device.create_command_encoder(&Default::default());
            for _ in 0..n {
                self.mover.encode(&mut enc, &self.move_bg, self.n_particles);
                self.encode_evaluate_and_bests(&mut enc);
            }
            self.ctx.queue.submit([enc.finish()]);
            left -= n;
        }
    }

    fn bests(&mut self) -> Vec<SwarmBest> {
        let raw: Vec<GpuSwarmBest> = self.ctx.read_back(
            &self.gbest,
            (self.n_swarms as usize * std::mem::size_of::<GpuSwarmBest>()) as u64,
        );
        raw.iter().map(|b| SwarmBest { x: b.x, f: b.f }).collect()
    }

    fn positions(&mut self) -> Vec<[f32; DIMS]> {
        self.ctx
            .read_back(&self.x, self.n_particles as u64 * DIMS as u64 * 4)
    }

    fn personal_best_f(&mut self) -> Vec<f32> {
        self.ctx
            .read_back(&self.pbest_f, self.n_particles as u64 * 4)
    }

    fn backend(&self) -> String {
        self.ctx.summary.to_string()
    }
}
