//! Launcher of `shaders/sextic_fitness.wgsl`: decision vectors → eq. 10 (fused samples, FK,
//! clearance, Δθ, ΔL), many scenarios in one dispatch. CPU twin:
//! [`crate::model::evaluate_fitness`].

use super::{
    chunk_items, clearance::no_wire_to_inf, AsKernel, Batch, ComputeKernel, GpuDhRow, GpuWire,
};
use crate::gpu::GpuContext;
use crate::kernels::shader::KernelSource;
use crate::model::{FitnessParams, FitnessResult, DIMS, JOINTS};
use bytemuck::{Pod, Zeroable};

/// `FitnessParams` of shaders/sextic_fitness.wgsl: what all scenarios of a launch share.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct GpuFitnessParams {
    /// The DH table.
    pub dh: [GpuDhRow; JOINTS],
    /// Particles.
    pub n: u32,
    /// K.
    pub samples: u32,
    /// η_1.
    pub eta1: f32,
    /// η_2.
    pub eta2: f32,
    /// Graded penalty weight.
    pub penalty: f32,
    /// Padding.
    pub _pad: [u32; 3],
}

/// `Scenario` of shaders/sextic_fitness.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuScenario {
    /// q_s.
    pub start: [f32; JOINTS],
    /// q_g.
    pub goal: [f32; JOINTS],
    /// θ̇(0).
    pub start_velocity: [f32; JOINTS],
    /// θ̈(0).
    pub start_acceleration: [f32; JOINTS],
    /// θ̇(T).
    pub goal_velocity: [f32; JOINTS],
    /// θ̈(T).
    pub goal_acceleration: [f32; JOINTS],
    /// First wire of this scenario in the wire array.
    pub wire_offset: u32,
    /// Its number of wires.
    pub wire_count: u32,
}

/// `FitnessOut` of shaders/sextic_fitness.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuFitnessOut {
    /// Δθ per joint.
    pub dtheta: [f32; JOINTS],
    /// Σ Δθ.
    pub sum_dtheta: f32,
    /// ΔL.
    pub path_length: f32,
    /// f.
    pub f: f32,
    /// Minimum clearance (the "no wire" sentinel without wires).
    pub min_clearance: f32,
    /// f_ob.
    pub f_ob: u32,
    /// Padding.
    pub _pad: u32,
}

impl GpuFitnessOut {
    /// As the model's result type ("no wire" as +∞).
    pub fn result(&self) -> FitnessResult<f32> {
        FitnessResult {
            f_ob: self.f_ob,
            dtheta: self.dtheta,
            sum_dtheta: self.sum_dtheta,
            path_length: self.path_length,
            f: self.f,
            min_clearance: no_wire_to_inf(self.min_clearance),
        }
    }
}

/// Scenarios in kernel form: one entry each, their wires concatenated, plus what they share.
#[derive(Debug, Clone)]
pub struct ScenarioSet {
    /// Shared parameters (robot, K, η, penalty); `n` is set per launch.
    pub params: GpuFitnessParams,
    /// Per-scenario boundary conditions and wire slices.
    pub scenarios: Vec<GpuScenario>,
    /// All wires.
    pub wires: Vec<GpuWire>,
}

impl ScenarioSet {
    /// Builds the set; every scenario must share the robot, radii-independent settings (K, η,
    /// penalty). Each may have its own start, goal, end derivatives, wires and radii.
    pub fn new(list: &[FitnessParams]) -> Result<ScenarioSet, String> {
        let first = list
            .first()
            .ok_or("a scenario set needs at least one scenario")?;
        let mut scenarios = Vec::with_capacity(list.len());
        let mut wires = Vec::new();
        for (k, p) in list.iter().enumerate() {
            if p.robot != first.robot
                || p.samples != first.samples
                || p.eta_joint != first.eta_joint
                || p.eta_path != first.eta_path
                || p.penalty != first.penalty
            {
                return Err(format!(
                    "scenario {k}: robot, samples, eta1, eta2 and penalty must equal scenario 0's"
                ));
            }
            let col = |c: usize| -> [f32; JOINTS] {
                std::array::from_fn(|i| p.end_derivatives[i][c] as f32)
            };
            scenarios.push(GpuScenario {
                start: p.start.map(|x| x as f32),
                goal: p.goal.map(|x| x as f32),
                start_velocity: col(0),
                start_acceleration: col(1),
                goal_velocity: col(2),
                goal_acceleration: col(3),
                wire_offset: wires.len() as u32,
                wire_count: p.wires.len() as u32,
            });
            wires.extend(
                p.wires
                    .iter()
                    .map(|w| GpuWire::new(w, p.link_radius, p.safety_margin)),
            );
        }
        if first.samples < 2 {
            return Err(format!("samples = {}: must be at least 2", first.samples));
        }
        Ok(ScenarioSet {
            params: GpuFitnessParams {
                dh: GpuDhRow::table(&first.robot),
                n: 0,
                samples: first.samples as u32,
                eta1: first.eta_joint as f32,
                eta2: first.eta_path as f32,
                penalty: first.penalty as f32,
                _pad: [0; 3],
            },
            scenarios,
            wires,
        })
    }
}

/// The compiled `sextic_fitness` kernel.
pub struct SexticFitnessKernel {
    kernel: ComputeKernel,
}

impl SexticFitnessKernel {
    /// Compiles the kernel.
    pub fn new(ctx: &GpuContext) -> SexticFitnessKernel {
        SexticFitnessKernel {
            kernel: ComputeKernel::new(ctx, KernelSource::SexticFitness),
        }
    }

    /// Uploads one launch: particle `i` is `x[i]` in scenario `scenario_of[i]`.
    pub fn prepare(
        &self,
        ctx: &GpuContext,
        set: &ScenarioSet,
        x: &[[f32; DIMS]],
        scenario_of: &[u32],
    ) -> Batch {
        assert_eq!(
            x.len(),
            scenario_of.len(),
            "one scenario index per particle"
        );
        let n = x.len() as u32;
        let params = GpuFitnessParams { n, ..set.params };
        let uniform = ctx.uniform_from("fitness params", &params);
        let xs = ctx.storage_from("fitness x", x);
        let idx = ctx.storage_from("fitness scenario index", scenario_of);
        let sc = ctx.storage_from("fitness scenarios", &set.scenarios);
        let wires = ctx.storage_from("fitness wires", &set.wires);
        let words = x.len() * std::mem::size_of::<GpuFitnessOut>() / 4;
        let output = ctx.poisoned_output("fitness out", words);
        let bind_group = self
            .kernel
            .bind(ctx, &[&uniform, &xs, &idx, &sc, &wires, &output]);
        Batch {
            bind_group,
            output_bytes: (words * 4) as u64,
            output,
            n,
            buffers: vec![uniform, xs, idx, sc, wires],
        }
    }

    /// Fitness of every particle. Scenario indices must be below `set.scenarios.len()`.
    pub fn run(
        &self,
        ctx: &GpuContext,
        set: &ScenarioSet,
        x: &[[f32; DIMS]],
        scenario_of: &[u32],
    ) -> Result<Vec<GpuFitnessOut>, String> {
        if x.len() != scenario_of.len() {
            return Err(format!(
                "{} particles but {} scenario indices",
                x.len(),
                scenario_of.len()
            ));
        }
        if let Some((i, &s)) = scenario_of
            .iter()
            .enumerate()
            .find(|(_, &s)| s as usize >= set.scenarios.len())
        {
            return Err(format!(
                "particle {i}: scenario {s} of {}",
                set.scenarios.len()
            ));
        }
        let chunk = chunk_items(ctx, std::mem::size_of::<GpuFitnessOut>() as u64);
        let mut out = Vec::with_capacity(x.len());
        for (xs, idx) in x.chunks(chunk).zip(scenario_of.chunks(chunk)) {
            out.extend(
                self.prepare(ctx, set, xs, idx)
                    .run::<GpuFitnessOut>(ctx, &self.kernel),
            );
        }
        Ok(out)
    }
}

impl AsKernel for SexticFitnessKernel {
    fn kernel(&self) -> &ComputeKernel {
        &self.kernel
    }
}
