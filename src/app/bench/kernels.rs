//! `psac bench kernels`: the fk, clearance and sextic_fitness kernels, end to end and alone,
//! beside the rayon float32 CPU path and the vectorised CPU engine (`psac::simd`) at each
//! batch size, the engine's GFLOP/s against this machine's measured FMA peak.

use super::{time_it, uniform};
use psac::config::Config;
use psac::gpu::{AdapterSummary, GpuContext};
use psac::kernels::cpu;
use psac::kernels::sextic_fitness::ScenarioSet;
use psac::kernels::{ClearanceKernel, FkKernel, GpuWire, SexticFitnessKernel};
use psac::model::DIMS;
use psac::model::{Wire, JOINTS, V3};
use serde::Serialize;
use std::f64::consts::TAU;

/// One measurement row.
#[derive(Debug, Clone, Serialize)]
pub struct KernelRow {
    /// Kernel name.
    pub kernel: &'static str,
    /// Items in the batch (configurations or particles).
    pub n: usize,
    /// What `*_per_s` counts.
    pub unit: &'static str,
    /// Units of work in one batch.
    pub work: f64,
    /// GPU, upload + dispatch + read-back (units/s).
    pub gpu_end_to_end_per_s: f64,
    /// GPU, dispatch + poll on resident data (units/s).
    pub gpu_kernel_only_per_s: f64,
    /// rayon float32 CPU path (units/s).
    pub cpu_f32_per_s: f64,
    /// gpu_end_to_end_per_s / cpu_f32_per_s.
    pub gpu_over_cpu: f64,
    /// The vectorised CPU engine (units/s), data in its blocks.
    pub cpu_simd_per_s: f64,
    /// cpu_simd_per_s / cpu_f32_per_s.
    pub simd_over_f32: f64,
    /// The vectorised engine's GFLOP/s by the counted FLOP model (`simd::flops`).
    pub simd_gflops: f64,
}

/// The whole report.
#[derive(Debug, Clone, Serialize)]
pub struct KernelReport {
    /// The adapter the GPU figures come from.
    pub adapter: AdapterSummary,
    /// rayon threads of the CPU baseline.
    pub cpu_threads: usize,
    /// The vectorised engine's instruction set (clearance and the fitness).
    pub simd_isa: &'static str,
    /// The instruction set of its kinematics batches.
    pub simd_fk_isa: &'static str,
    /// This machine's float32 FMA peak on its widest instruction set, every thread busy
    /// (GFLOP/s, measured: independent FMA chains).
    pub peak_gflops: f64,
    /// Rows, kernel by kernel and size by size.
    pub rows: Vec<KernelRow>,
    /// The JAX and numpy peers in the same invocation (`--peer`).
    pub peers: Option<super::peers::PeerReport>,
}

/// Seconds of one batch on each path.
struct Times {
    e2e: f64,
    kern: f64,
    cpu: f64,
    simd: f64,
}

fn row(
    kernel: &'static str,
    n: usize,
    unit: &'static str,
    work: f64,
    t: Times,
    flops_per_unit: f64,
) -> KernelRow {
    KernelRow {
        kernel,
        n,
        unit,
        work,
        gpu_end_to_end_per_s: work / t.e2e,
        gpu_kernel_only_per_s: work / t.kern,
        cpu_f32_per_s: work / t.cpu,
        gpu_over_cpu: t.cpu / t.e2e,
        cpu_simd_per_s: work / t.simd,
        simd_over_f32: t.cpu / t.simd,
        simd_gflops: work / t.simd * flops_per_unit / 1e9,
    }
}

/// The fitness kernel, its rayon twin and the vectorised engine at each of `particle_sizes`.
fn fitness_rows(
    ctx: &GpuContext,
    config: &Config,
    fitness: &SexticFitnessKernel,
    particle_sizes: &[usize],
    seed: &mut u64,
) -> Vec<KernelRow> {
    use psac::simd::{FitnessBatch, FitnessScenario, Isa};
    let isa = Isa::detect();
    let mut rows = Vec::new();
    let params = config.fitness_params();
    let set = ScenarioSet::new(std::slice::from_ref(&params)).expect("one scenario");
    let t = &config.trajectory;
    for &n in particle_sizes {
        let x: Vec<[f32; DIMS]> = (0..n)
            .map(|_| {
                let mut x: [f32; DIMS] =
                    std::array::from_fn(|_| uniform(seed, t.a6_min, t.a6_max) as f32);
                x[JOINTS] = uniform(seed, t.duration_min, t.duration_max) as f32;
                x
            })
            .collect();
        let idx = vec![0u32; n];
        let batch = fitness.prepare(ctx, &set, &x, &idx);
        let e2e = time_it(|| drop(fitness.run(ctx, &set, &x, &idx)));
        let kern = time_it(|| ctx.wait(batch.submit_kernel(ctx, fitness)));
        let scenarios = std::slice::from_ref(&params);
        let cpu = time_it(|| drop(cpu::fitness_batch(scenarios, &x, &idx)));
        let fast = [FitnessScenario::new(&params)];
        let batch = FitnessBatch {
            scenarios: &fast,
            population: n,
        };
        let mut f = vec![0.0f32; n];
        let simd_t = time_it(|| batch.evaluate(isa, &x, &mut f));
        let t = Times {
            e2e,
            kern,
            cpu,
            simd: simd_t,
        };
        let flops = fast[0].flops();
        rows.push(row(
            "sextic_fitness",
            n,
            "particle-evaluations",
            n as f64,
            t,
            flops,
        ));
    }
    rows
}

/// Runs every kernel at `config_sizes` (fk, clearance) and `particle_sizes` (fitness).
pub fn bench_kernels(
    ctx: &GpuContext,
    config: &Config,
    config_sizes: &[usize],
    particle_sizes: &[usize],
) -> KernelReport {
    use psac::simd::{self, DhLanes, FkBatch, Isa};
    let robot = config.robot_model();
    let isa = Isa::detect();
    let dh = DhLanes::new(&robot);
    let inv_a: [f32; JOINTS] = std::array::from_fn(|i| {
        let r = robot.dh[i];
        simd::geometry::inv_or_zero((r.a * r.a + r.d * r.d) as f32)
    });
    let mut seed = config.run.seed;
    let mut rows = Vec::new();
    let fk = FkKernel::new(ctx);
    let clearance = ClearanceKernel::new(ctx);
    let fitness = SexticFitnessKernel::new(ctx);

    // Four wires: the paper's and three more.
    let mut wires = config.wires();
    while wires.len() < 4 {
        let mut p = || std::array::from_fn(|_| uniform(&mut seed, -80.0, 80.0));
        wires.push(Wire {
            from: p(),
            to: p(),
            radius: config.scenario.wire_radius,
        });
    }
    let (lr, safety) = (config.robot.link_radius, config.scenario.safety_margin);
    let gpu_wires: Vec<GpuWire> = wires.iter().map(|w| GpuWire::new(w, lr, safety)).collect();

    for &n in config_sizes {
        let q: Vec<[f32; JOINTS]> = (0..n)
            .map(|_| std::array::from_fn(|_| uniform(&mut seed, -TAU, TAU) as f32))
            .collect();
        let batch = fk.prepare(ctx, &robot, &q);
        let e2e = time_it(|| drop(fk.run(ctx, &robot, &q)));
        let kern = time_it(|| ctx.wait(batch.submit_kernel(ctx, &fk)));
        let cpu = time_it(|| drop(cpu::fk_batch(&robot, &q)));
        let mut packed = FkBatch::pack(&q);
        let fk_isa = Isa::for_kinematics();
        let simd_t = time_it(|| simd::fk::fk(fk_isa, &dh, &mut packed));
        let t = Times {
            e2e,
            kern,
            cpu,
            simd: simd_t,
        };
        rows.push(row("fk", n, "configs", n as f64, t, simd::flops::fk(&dh)));

        let points = fk.run(ctx, &robot, &q);
        let cpu_points: Vec<[V3<f32>; JOINTS + 1]> = points
            .iter()
            .map(|p| p.map(|c| V3::new(c[0], c[1], c[2])))
            .collect();
        let pairs = (n * JOINTS * wires.len()) as f64;
        let batch = clearance.prepare(ctx, &points, &gpu_wires);
        let e2e = time_it(|| drop(clearance.run(ctx, &points, &gpu_wires)));
        let kern = time_it(|| ctx.wait(batch.submit_kernel(ctx, &clearance)));
        let cpu = time_it(|| drop(cpu::clearance_batch(&cpu_points, &wires, lr, safety)));
        let mut out = vec![[simd::F::zero(); JOINTS + 1]; packed.points.len()];
        let simd_t = time_it(|| {
            simd::geometry::link_clearance(
                isa,
                &inv_a,
                &packed.points,
                &wires,
                lr,
                safety,
                &mut out,
            )
        });
        let t = Times {
            e2e,
            kern,
            cpu,
            simd: simd_t,
        };
        let pair_flops = simd::flops::SEGMENT + 3.0;
        rows.push(row("clearance", n, "link-wire pairs", pairs, t, pair_flops));
    }

    rows.extend(fitness_rows(
        ctx,
        config,
        &fitness,
        particle_sizes,
        &mut seed,
    ));
    KernelReport {
        adapter: ctx.summary.clone(),
        cpu_threads: rayon::current_num_threads(),
        simd_isa: isa.name(),
        simd_fk_isa: Isa::for_kinematics().name(),
        peak_gflops: simd::flops::measured_peak(Isa::available()[0], 0.5),
        rows,
        peers: None,
    }
}

impl KernelReport {
    /// The report as an aligned text table.
    pub fn table(&self) -> String {
        let mut s =
            format!(
            "adapter: {}\nCPU baseline: rayon float32 (scalar per item), {} threads; vectorised \
             engine: {} (fk: {}), measured FMA peak (widest target) {:.0} GFLOP/s\n\n{:<15} {:>9} {:>12} {:>12} {:>12} \
             {:>12} {:>8} {:>8} {:>7}\n",
            self.adapter, self.cpu_threads, self.simd_isa, self.simd_fk_isa, self.peak_gflops, "kernel", "n",
            "GPU e2e/s", "GPU kern/s", "CPU f32/s", "CPU simd/s", "simd/f32", "GFLOP/s", "%peak"
        );
        for r in &self.rows {
            s += &format!(
                "{:<15} {:>9} {:>12.4e} {:>12.4e} {:>12.4e} {:>12.4e} {:>8.1} {:>8.1} {:>7.1}\n",
                r.kernel,
                r.n,
                r.gpu_end_to_end_per_s,
                r.gpu_kernel_only_per_s,
                r.cpu_f32_per_s,
                r.cpu_simd_per_s,
                r.simd_over_f32,
                r.simd_gflops,
                100.0 * r.simd_gflops / self.peak_gflops
            );
        }
        s += "units: fk configs, clearance link-wire pairs, sextic_fitness particle-evaluations \
              (FLOPs counted without early exit)\n";
        if let Some(p) = &self.peers {
            s += &p.table();
        }
        s
    }
}
