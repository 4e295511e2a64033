//! `psac bench`: the whole engine on this machine and adapter, each figure beside its CPU
//! baseline measured in the same process: the kernels (`psac bench kernels`), the device swarm
//! (`bench pso`), the env (`bench env`), the learner (`bench sac`, in [`sac`], with the PyTorch
//! peer under `--peer`) and the full training loop.
//!
//! Kernel GPU times are from submit to results available on the host (upload, dispatch, poll
//! and read-back: `end_to_end`), and for the kernel alone on data already on the device
//! (`kernel_only`: submit and poll). Each figure is the median of repeated runs after a warm-up.

pub mod command;
pub mod sac;

pub use sac::{bench_sac, PeerBench, SacBench, SacRow};

use crate::config::Config;
use crate::cpu;
use crate::gpu::{AdapterSummary, GpuContext};
use crate::kernels::sextic_fitness::ScenarioSet;
use crate::kernels::{ClearanceKernel, FkKernel, GpuWire, SexticFitnessKernel};
use crate::model::DIMS;
use crate::model::{Wire, JOINTS, V3};
use serde::Serialize;
use std::f64::consts::TAU;
use std::time::Instant;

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
}

/// The whole report.
#[derive(Debug, Clone, Serialize)]
pub struct KernelReport {
    /// The adapter the GPU figures come from.
    pub adapter: AdapterSummary,
    /// rayon threads of the CPU baseline.
    pub cpu_threads: usize,
    /// Rows, kernel by kernel and size by size.
    pub rows: Vec<KernelRow>,
}

/// Median seconds of `f` over repeated runs (a warm-up first, unless one run takes > 1 s).
fn time_it(mut f: impl FnMut()) -> f64 {
    let t = Instant::now();
    f();
    let first = t.elapsed().as_secs_f64();
    let mut samples = Vec::new();
    if first > 1.0 {
        samples.push(first);
    }
    let start = Instant::now();
    while samples.len() < 3 || (start.elapsed().as_secs_f64() < 0.5 && samples.len() < 20) {
        let t = Instant::now();
        f();
        samples.push(t.elapsed().as_secs_f64());
        if first > 1.0 && samples.len() >= 2 {
            break;
        }
    }
    samples.sort_by(f64::total_cmp);
    samples[samples.len() / 2]
}

fn row(
    kernel: &'static str,
    n: usize,
    unit: &'static str,
    work: f64,
    e2e: f64,
    kern: f64,
    cpu: f64,
) -> KernelRow {
    KernelRow {
        kernel,
        n,
        unit,
        work,
        gpu_end_to_end_per_s: work / e2e,
        gpu_kernel_only_per_s: work / kern,
        cpu_f32_per_s: work / cpu,
        gpu_over_cpu: cpu / e2e,
    }
}

/// Deterministic pseudo-random numbers for bench inputs (splitmix64).
fn uniform(seed: &mut u64, lo: f64, hi: f64) -> f64 {
    *seed = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *seed;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    lo + (hi - lo) * (z >> 11) as f64 / (1u64 << 53) as f64
}

/// Runs every kernel at `config_sizes` (fk, clearance) and `particle_sizes` (fitness).
pub fn bench_kernels(
    ctx: &GpuContext,
    config: &Config,
    config_sizes: &[usize],
    particle_sizes: &[usize],
) -> KernelReport {
    let robot = config.robot_model();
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
        rows.push(row("fk", n, "configs", n as f64, e2e, kern, cpu));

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
        rows.push(row(
            "clearance",
            n,
            "link-wire pairs",
            pairs,
            e2e,
            kern,
            cpu,
        ));
    }

    let params = config.fitness_params();
    let set = ScenarioSet::new(std::slice::from_ref(&params)).expect("one scenario");
    let t = &config.trajectory;
    for &n in particle_sizes {
        let x: Vec<[f32; DIMS]> = (0..n)
            .map(|_| {
                let mut x: [f32; DIMS] =
                    std::array::from_fn(|_| uniform(&mut seed, t.a6_min, t.a6_max) as f32);
                x[JOINTS] = uniform(&mut seed, t.duration_min, t.duration_max) as f32;
                x
            })
            .collect();
        let idx = vec![0u32; n];
        let batch = fitness.prepare(ctx, &set, &x, &idx);
        let e2e = time_it(|| drop(fitness.run(ctx, &set, &x, &idx)));
        let kern = time_it(|| ctx.wait(batch.submit_kernel(ctx, &fitness)));
        let scenarios = std::slice::from_ref(&params);
        let cpu = time_it(|| drop(cpu::fitness_batch(scenarios, &x, &idx)));
        rows.push(row(
            "sextic_fitness",
            n,
            "particle-evaluations",
            n as f64,
            e2e,
            kern,
            cpu,
        ));
    }
    KernelReport {
        adapter: ctx.summary.clone(),
        cpu_threads: rayon::current_num_threads(),
        rows,
    }
}

impl KernelReport {
    /// The report as an aligned text table.
    pub fn table(&self) -> String {
        let mut s = format!(
            "adapter: {}\nCPU baseline: rayon float32, {} threads\n\n{:<15} {:>9} {:<21} {:>14} {:>14} {:>14} {:>9}\n",
            self.adapter, self.cpu_threads, "kernel", "n", "unit", "GPU e2e/s", "GPU kernel/s", "CPU f32/s", "GPU/CPU"
        );
        for r in &self.rows {
            s += &format!(
                "{:<15} {:>9} {:<21} {:>14.4e} {:>14.4e} {:>14.4e} {:>9.2}\n",
                r.kernel,
                r.n,
                r.unit,
                r.gpu_end_to_end_per_s,
                r.gpu_kernel_only_per_s,
                r.cpu_f32_per_s,
                r.gpu_over_cpu
            );
        }
        s
    }
}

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
    let problem = SwarmProblem::from_config(config)?;
    let (spec, params) = (problem.spec, problem.swarm_params);
    let mut gpu = GpuSwarms::new(ctx, &spec, &params)?;
    let g = optimise(&mut gpu, &spec, |_| {});
    let mut cpu = CpuSwarms::new(&spec, params);
    let c = optimise(&mut cpu, &spec, |_| {});
    let best = |r: &crate::pso::PsoRun| r.bests.iter().map(|b| b.f).fold(f32::INFINITY, f32::min);
    Ok(PsoBench {
        adapter: ctx.summary.clone(),
        cpu_threads: rayon::current_num_threads(),
        scenarios: problem.batch.list.len(),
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

/// One row of `psac bench env`.
#[derive(Debug, Clone, Serialize)]
pub struct EnvRow {
    /// Instances.
    pub n: usize,
    /// Device, actions and state resident (dispatch + poll): env-steps/s.
    pub gpu_resident_steps_per_s: f64,
    /// Device with host actions in and results out every step: env-steps/s.
    pub gpu_host_io_steps_per_s: f64,
    /// The CPU twin (rayon, float64): env-steps/s.
    pub cpu_steps_per_s: f64,
    /// gpu_resident / cpu.
    pub gpu_resident_over_cpu: f64,
}

/// `psac bench env`.
#[derive(Debug, Clone, Serialize)]
pub struct EnvReport {
    /// The device adapter.
    pub adapter: AdapterSummary,
    /// rayon threads of the CPU twin.
    pub cpu_threads: usize,
    /// Rows by instance count.
    pub rows: Vec<EnvRow>,
}

/// Env-steps/s at each instance count on the device and on the CPU twin (random actions,
/// the config's scenarios).
pub fn bench_env(ctx: &GpuContext, config: &Config, sizes: &[usize]) -> Result<EnvReport, String> {
    use crate::env::{cpu::CpuEnv, EnvSetup, VecEnv};
    use crate::kernels::env::GpuEnv;
    let mut seed = config.run.seed;
    let mut rows = Vec::new();
    for &n in sizes {
        let setup = EnvSetup::from_config(config, n)?;
        let actions: Vec<[f32; JOINTS]> = (0..n)
            .map(|_| std::array::from_fn(|_| uniform(&mut seed, -1.0, 1.0) as f32))
            .collect();
        let mut gpu = GpuEnv::new(ctx, setup.clone())?;
        gpu.write_actions(&actions);
        // Enough steps per timing that a launch is not all there is to measure.
        let reps = (262_144 / n).clamp(1, 256);
        let resident = time_it(|| ctx.wait(gpu.step_resident(reps))) / reps as f64;
        let host = time_it(|| drop(gpu.step(&actions)));
        let mut cpu = CpuEnv::new(setup);
        let c = time_it(|| drop(cpu.step(&actions)));
        rows.push(EnvRow {
            n,
            gpu_resident_steps_per_s: n as f64 / resident,
            gpu_host_io_steps_per_s: n as f64 / host,
            cpu_steps_per_s: n as f64 / c,
            gpu_resident_over_cpu: c / resident,
        });
    }
    Ok(EnvReport {
        adapter: ctx.summary.clone(),
        cpu_threads: rayon::current_num_threads(),
        rows,
    })
}

impl EnvReport {
    /// As a text table.
    pub fn table(&self) -> String {
        let mut s = format!(
            "adapter: {}\nCPU twin: rayon float64, {} threads\n\n{:>7} {:>18} {:>18} {:>16} {:>10}\n",
            self.adapter, self.cpu_threads, "N", "GPU resident/s", "GPU host I/O/s", "CPU twin/s", "GPU/CPU"
        );
        for r in &self.rows {
            s += &format!(
                "{:>7} {:>18.4e} {:>18.4e} {:>16.4e} {:>10.2}\n",
                r.n,
                r.gpu_resident_steps_per_s,
                r.gpu_host_io_steps_per_s,
                r.cpu_steps_per_s,
                r.gpu_resident_over_cpu
            );
        }
        s
    }
}

/// One row of the training-loop part of `psac bench`.
#[derive(Debug, Clone, Serialize)]
pub struct LoopRow {
    /// Where the loop ran.
    pub backend: String,
    /// Members trained together.
    pub k: usize,
    /// Env instances per member.
    pub num_envs: usize,
    /// Gradient steps per vector step.
    pub updates_per_step: usize,
    /// Aggregate env steps/s (all members' instances).
    pub env_steps_per_s: f64,
    /// Batched gradient steps/s.
    pub updates_per_s: f64,
    /// Aggregate agent-updates/s (K × updates/s).
    pub agent_updates_per_s: f64,
}

/// `psac bench`'s learner rows: aggregate agent-updates/s of K batched learners on the
/// adapter, beside the CPU learner (burn flex) at the same K.
#[derive(Debug, Clone, Serialize)]
pub struct LearnerRow {
    /// Members.
    pub k: usize,
    /// On the adapter (burn wgpu).
    pub agent_updates_per_s: f64,
    /// Over the adapter's K = 1 rate.
    pub over_k1: f64,
    /// On the CPU (burn flex).
    pub cpu_agent_updates_per_s: f64,
    /// Adapter over CPU at this K.
    pub gpu_over_cpu: f64,
}

/// `psac bench`: the whole engine on this machine and adapter.
#[derive(Debug, Clone, Serialize)]
pub struct EngineBench {
    /// The adapter the device figures come from.
    pub adapter: String,
    /// Whether this build has burn's autotune (the `autotune` cargo feature).
    pub autotune: bool,
    /// Kernels vs the rayon CPU path.
    pub kernels: KernelReport,
    /// Env steps/s vs the CPU twin.
    pub env: EnvReport,
    /// SAC updates (every K, both backends).
    pub sac: SacBench,
    /// Aggregate agent-updates/s per K on the adapter, with the CPU beside it.
    pub learners: Vec<LearnerRow>,
    /// Aggregate agent-updates/s at K = 32 over K = 1, on the adapter.
    pub k32_over_k1: f64,
    /// The full training loop (act, env step, replay insert, sample, update) on both paths.
    pub training: Vec<LoopRow>,
    /// Wall time of the whole bench (s).
    pub wall_s: f64,
}

/// The full training loop for `k` members of `num_envs` instances each on `backend`, with
/// `updates_per_step` gradient steps per vector step: a warm-up epoch, then the rates of a
/// timed epoch of `vector_steps` vector steps (in a scratch directory, removed afterwards).
pub fn bench_loop(
    config: &Config,
    backend: &crate::train::Backend,
    k: usize,
    num_envs: usize,
    updates_per_step: usize,
    vector_steps: usize,
) -> Result<LoopRow, String> {
    let n = num_envs;
    let mut c = config.clone();
    c.env.num_envs = n;
    c.train.updates_per_step = updates_per_step;
    let epoch = n * vector_steps;
    c.run.env_steps = 2 * epoch;
    c.run.epoch_env_steps = epoch;
    // Learn from the first vector step on that fills a minibatch.
    c.train.learning_starts = 0;
    c.train.checkpoint_every = 1_000_000;
    c.train.algo = crate::config::Algo::Dsac;
    let name = match backend {
        crate::train::Backend::Cpu => "cpu".to_string(),
        crate::train::Backend::Gpu(_) => "gpu".to_string(),
    };
    let dir = std::env::temp_dir().join(format!(
        "psac-bench-loop-{}-{name}-{k}-{n}-{updates_per_step}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    c.run.out_dir = dir.clone();
    let members = (0..k)
        .map(|i| {
            let mut m = crate::train::member(&c);
            m.seed = i as u64;
            m
        })
        .collect();
    let result = (|| {
        let mut t = crate::train::Trainer::open_members(c, members, backend, false, None)
            .map_err(|e| e.to_string())?;
        t.epoch().map_err(|e| e.to_string())?;
        let rows = t.epoch().map_err(|e| e.to_string())?;
        let r = rows.first().ok_or("no member left")?;
        Ok(LoopRow {
            backend: t.env.backend(),
            k,
            num_envs: n,
            updates_per_step,
            env_steps_per_s: r.env_steps_per_s * k as f64,
            updates_per_s: r.updates_per_s,
            agent_updates_per_s: r.updates_per_s * k as f64,
        })
    })();
    let _ = std::fs::remove_dir_all(&dir);
    result
}

/// Everything `psac bench` measures; `quick` for a smoke run (smaller batches, K up to 32).
pub fn bench_engine(ctx: &GpuContext, config: &Config, quick: bool) -> Result<EngineBench, String> {
    let start = Instant::now();
    // Sizes: kernel batches, env instances, learner K, training-loop K, repetitions.
    let (configs, particles, env_sizes): (&[usize], &[usize], &[usize]) = if quick {
        (&[1_000], &[2_000], &[64, 4_096])
    } else {
        (&[1_000, 100_000], &[2_000, 200_000], &[64, 1_024, 16_384])
    };
    let (ks, loop_ks, reps): (&[usize], &[usize], usize) = if quick {
        (&[1, 8, 32], &[1], 2)
    } else {
        (&[1, 8, 32, 128], &[1, 8], 5)
    };
    let kernels = bench_kernels(ctx, config, configs, particles);
    let env = bench_env(ctx, config, env_sizes)?;
    // Enough vector steps that a minibatch fills in the warm-up epoch.
    let steps_for = |n: usize| {
        let v = if quick { 4 } else { 16 };
        v.max(config.sac.batch_size.div_ceil(n))
    };
    let n = config.env.num_envs;
    // The CPU loops before burn's wgpu device is opened (by the adapter's learner rows):
    // from then on cubecl's device-server threads wake every 150 µs, a tax on CPU figures.
    let cpu = crate::train::Backend::Cpu;
    let mut cpu_loops = Vec::new();
    for &k in loop_ks {
        cpu_loops.push(bench_loop(config, &cpu, k, n, 1, steps_for(n))?);
    }
    // The CPU loop as studies run it: 16 envs, one update per vector step and one per env step.
    let mut study_loops = Vec::new();
    for ups in [1, 16] {
        study_loops.push(bench_loop(config, &cpu, 1, 16, ups, steps_for(16))?);
    }
    let sac = bench_sac(config, ks, Some(ctx), reps)?;
    let rate = |gpu: bool, k: usize| {
        sac.learners
            .iter()
            .find(|r| r.k == k && r.backend.ends_with("(burn wgpu)") == gpu)
            .map_or(f64::NAN, |r| r.agent_updates_per_s)
    };
    let learners: Vec<LearnerRow> = ks
        .iter()
        .map(|&k| LearnerRow {
            k,
            agent_updates_per_s: rate(true, k),
            over_k1: rate(true, k) / rate(true, 1),
            cpu_agent_updates_per_s: rate(false, k),
            gpu_over_cpu: rate(true, k) / rate(false, k),
        })
        .collect();
    // Rows in the order: per K, the CPU loop then the device loop; then the study loops.
    let mut training = Vec::new();
    for (&k, cpu_row) in loop_ks.iter().zip(cpu_loops) {
        training.push(cpu_row);
        let gpu = crate::train::Backend::Gpu(ctx);
        training.push(bench_loop(config, &gpu, k, n, 1, steps_for(n))?);
    }
    training.extend(study_loops);
    Ok(EngineBench {
        adapter: ctx.summary.to_string(),
        autotune: cfg!(feature = "autotune"),
        kernels,
        env,
        k32_over_k1: rate(true, 32) / rate(true, 1),
        sac,
        learners,
        training,
        wall_s: start.elapsed().as_secs_f64(),
    })
}

impl EngineBench {
    /// As text: each part's table, then the summary.
    pub fn table(&self) -> String {
        let mut s = format!(
            "psac bench on {} (burn autotune {})\n\n",
            self.adapter,
            if self.autotune {
                "on"
            } else {
                "off: build with --features autotune"
            }
        );
        s += &self.kernels.table();
        s += "\n";
        s += &self.env.table();
        s += "\n";
        s += &self.sac.table();
        s += &format!(
            "\nbatched learners on the adapter (aggregate agent-updates/s)\n{:>5} {:>16} {:>8} {:>16} {:>10}\n",
            "K", "adapter", "vs K=1", "CPU (flex)", "GPU/CPU"
        );
        for r in &self.learners {
            s += &format!(
                "{:>5} {:>16.1} {:>8.2} {:>16.1} {:>10.2}\n",
                r.k, r.agent_updates_per_s, r.over_k1, r.cpu_agent_updates_per_s, r.gpu_over_cpu
            );
        }
        s += &format!("k32_over_k1 = {:.2}\n", self.k32_over_k1);
        s += &format!(
            "\nfull training loop (act, env step, replay, update)\n{:<48} {:>4} {:>6} {:>12} {:>14} {:>12} {:>18}\n",
            "backend", "K", "envs", "updates/step", "env steps/s", "updates/s", "agent-updates/s"
        );
        for r in &self.training {
            s += &format!(
                "{:<48} {:>4} {:>6} {:>12} {:>14.1} {:>12.2} {:>18.2}\n",
                r.backend,
                r.k,
                r.num_envs,
                r.updates_per_step,
                r.env_steps_per_s,
                r.updates_per_s,
                r.agent_updates_per_s
            );
        }
        s += &format!("\nbench wall time {:.1} s\n", self.wall_s);
        s
    }
}
