//! `psac bench pso`: the device swarm and its CPU twin on the same scenarios and seed.

use psac::config::Config;
use psac::gpu::{AdapterSummary, GpuContext};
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
    /// Planning latency on the CPU twin (the vectorised fitness).
    pub latency: PlanLatency,
    /// The JAX and numpy peers in the same invocation (`--peer`).
    pub peers: Option<super::peers::PeerReport>,
}

/// Wall times of plans on the CPU twin: `population` particles × `iterations`.
#[derive(Debug, Clone, Serialize)]
pub struct PlanLatency {
    /// Particles per swarm.
    pub population: usize,
    /// Iterations of each plan.
    pub iterations: usize,
    /// Plans of the config's first scenario, each from another seed.
    pub one_runs: usize,
    /// Their median wall time (s).
    pub one_p50_s: f64,
    /// Their 95th percentile (s).
    pub one_p95_s: f64,
    /// Random scenarios (the config's arm, `scenario.random`'s distribution).
    pub many: usize,
    /// All of them planned as one batch of swarms: wall time (s).
    pub many_batch_s: f64,
    /// Each of them planned alone: median wall time (s).
    pub many_p50_s: f64,
    /// Each alone: 95th percentile (s).
    pub many_p95_s: f64,
}

/// The q-quantile of sorted `v` (nearest rank).
fn quantile(v: &[f64], q: f64) -> f64 {
    v[((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1]
}

/// Plan latencies on the CPU twin: `runs` plans of the config's first scenario, and `many`
/// random scenarios as one batch and one at a time.
pub fn plan_latency(config: &Config, runs: usize, many: usize) -> Result<PlanLatency, String> {
    use psac::pso::{cpu::CpuSwarms, optimise, PsoSpec, SwarmProblem};
    let problem = psac::problem::Problem::resolve(config)?;
    let sp = SwarmProblem::of(config, &problem);
    let time_one = |spec: &PsoSpec, params: Vec<psac::model::FitnessParams>| {
        let mut s = CpuSwarms::new(spec, params);
        optimise(&mut s, spec, |_| {}).wall_s
    };
    let mut one: Vec<f64> = (0..runs as u64)
        .map(|k| {
            let spec = PsoSpec {
                seed: sp.spec.seed.wrapping_add(k),
                ..sp.spec.clone()
            };
            time_one(&spec, vec![sp.swarm_params[0].clone()])
        })
        .collect();
    one.sort_by(f64::total_cmp);
    let mut c = config.clone();
    c.scenario.distribution = psac::config::Distribution::Random;
    c.scenario.count = many;
    let problem = psac::problem::Problem::resolve(&c)?;
    let mp = SwarmProblem::of(&c, &problem);
    let many_batch_s = time_one(&mp.spec, mp.swarm_params.clone());
    let mut alone: Vec<f64> = mp
        .swarm_params
        .iter()
        .map(|p| time_one(&mp.spec, vec![p.clone()]))
        .collect();
    alone.sort_by(f64::total_cmp);
    Ok(PlanLatency {
        population: sp.spec.population,
        iterations: sp.spec.iterations,
        one_runs: runs,
        one_p50_s: quantile(&one, 0.5),
        one_p95_s: quantile(&one, 0.95),
        many,
        many_batch_s,
        many_p50_s: quantile(&alone, 0.5),
        many_p95_s: quantile(&alone, 0.95),
    })
}

/// Runs the configured swarms once on the device and once on the CPU twin.
pub fn bench_pso(ctx: &GpuContext, config: &Config, quick: bool) -> Result<PsoBench, String> {
    use psac::pso::gpu::GpuSwarms;
    use psac::pso::{cpu::CpuSwarms, optimise, SwarmProblem};
    let problem = psac::problem::Problem::resolve(config)?;
    let swarms = SwarmProblem::of(config, &problem);
    let (spec, params) = (swarms.spec, swarms.swarm_params);
    let mut gpu = GpuSwarms::new(ctx, &spec, &params)?;
    let g = optimise(&mut gpu, &spec, |_| {});
    let mut cpu = CpuSwarms::new(&spec, params);
    let c = optimise(&mut cpu, &spec, |_| {});
    eprintln!("measuring plan latencies on the CPU twin ...");
    let latency = if quick {
        plan_latency(config, 5, 64)?
    } else {
        plan_latency(config, 21, 1024)?
    };
    let best = |r: &psac::pso::PsoRun| r.bests.iter().map(|b| b.f).fold(f32::INFINITY, f32::min);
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
        latency,
        peers: None,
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
        ) + &self.latency.table()
            + &self.peers.as_ref().map(|p| p.table()).unwrap_or_default()
    }
}

impl PlanLatency {
    /// As text.
    pub fn table(&self) -> String {
        format!(
            "\nplan latency on the CPU twin ({} particles × {} iterations):\n  \
             one scenario, {} seeds: p50 {:.2} ms, p95 {:.2} ms\n  \
             {} random scenarios: {:.2} s as one batch; alone each: p50 {:.2} ms, p95 {:.2} ms\n",
            self.population,
            self.iterations,
            self.one_runs,
            1e3 * self.one_p50_s,
            1e3 * self.one_p95_s,
            self.many,
            self.many_batch_s,
            1e3 * self.many_p50_s,
            1e3 * self.many_p95_s
        )
    }
}
