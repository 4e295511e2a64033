//! `psac bench pso`: the device swarm and its CPU twin on the same scenarios and seed.

use crate::config::Config;
use crate::gpu::{AdapterSummary, GpuContext};
use serde::Serialize;

/// `psac bench pso`: the device swarm and its CPU twin on the same scenarios and seed.
#[derive(Debug, Clone, Serialize)]
pub struct PsoBench {
    /// The adapter of the device figures.
    pub adapter: AdapterSummary,
    /// rayon threads of the CPU twin.
    pub cpu_threads: usize,
    /// Swarms.
    pub scenarios: usize,
    /// Particles per swarm.
    pub population: usize,
    /// Iterations.
    pub iterations: usize,
    /// Fitness evaluations per run.
    pub evaluations: u64,
    /// Device wall time (s).
    pub gpu_wall_s: f64,
    /// CPU twin wall time (s).
    pub cpu_wall_s: f64,
    /// Device particle-evaluations/s.
    pub gpu_evaluations_per_s: f64,
    /// CPU twin particle-evaluations/s.
    pub cpu_evaluations_per_s: f64,
    /// gpu / cpu.
    pub gpu_over_cpu: f64,
    /// Best f over swarms, device.
    pub gpu_best_f: f32,
    /// Best f over swarms, CPU twin.
    pub cpu_best_f: f32,
}

/// Runs the configured swarms once on the device and once on the CPU twin.
pub fn bench_pso(ctx: &GpuContext, config: &Config) -> Result<PsoBench, String> {
    use crate::kernels::pso::GpuSwarms;
    use crate::pso::{cpu::CpuSwarms, optimise, SwarmProblem};
    let problem = crate::problem::Problem::resolve(config)?;
    let swarms = SwarmProblem::new(config, &problem);
    let (spec, params) = (swarms.spec, swarms.swarm_params);
    let mut gpu = GpuSwarms::new(ctx, &spec, &params)?;
    let g = optimise(&mut gpu, &spec, |_| {});
    let mut cpu = CpuSwarms::new(&spec, params);
    let c = optimise(&mut cpu, &spec, |_| {});
    let best = |r: &crate::pso::PsoRun| r.bests.iter().map(|b| b.f).fold(f32::INFINITY, f32::min);
    Ok(PsoBench {
        adapter: ctx.summary.clone(),
        cpu_threads: rayon::current_num_threads(),
        scenarios: problem.scenarios.len(),
        population: spec.population,
        iterations: g.iterations,
        evaluations: g.evaluations,
        gpu_wall_s: g.wall_s,
        cpu_wall_s: c.wall_s,
        gpu_evaluations_per_s: g.evaluations as f64 / g.wall_s,
        cpu_evaluations_per_s: c.evaluations as f64 / c.wall_s,
        gpu_over_cpu: c.wall_s / g.wall_s,
        gpu_best_f: best(&g),
        cpu_best_f: best(&c),
    })
}

impl PsoBench {
    /// As a text table.
    pub fn table(&self) -> String {
        format!(
            "adapter: {}\nPSO: {} swarms × {} particles × {} iterations = {} evaluations\n\n\
             {:<22} {:>10} {:>16} {:>12}\n{:<22} {:>10.3} {:>16.4e} {:>12.6}\n{:<22} {:>10.3} {:>16.4e} {:>12.6}\n\nGPU/CPU: {:.2}\n",
            self.adapter, self.scenarios, self.population, self.iterations, self.evaluations,
            "backend", "wall_s", "evaluations/s", "best f",
            "device", self.gpu_wall_s, self.gpu_evaluations_per_s, self.gpu_best_f,
            format!("cpu twin ({} threads)", self.cpu_threads), self.cpu_wall_s, self.cpu_evaluations_per_s, self.cpu_best_f,
            self.gpu_over_cpu
        )
    }
}
