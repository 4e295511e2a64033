//! `psac bench` without a part ([`bench_engine`]): the kernels, the env and the learner at
//! their own sizes, the batched learners per K on the adapter beside the CPU, and the full
//! training loop ([`bench_loop`]) on both paths.

use super::{bench_env, bench_kernels, bench_sac, EnvReport, KernelReport, SacBench};
use psac::config::Config;
use psac::gpu::device::Backend;
use serde::Serialize;
use std::time::Instant;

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
    backend: &Backend,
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
    c.train.algo = psac::config::Algo::Dsac;
    let name = match backend {
        Backend::Cpu => "cpu".to_string(),
        Backend::Gpu(_) => "gpu".to_string(),
    };
    let dir = std::env::temp_dir().join(format!(
        "psac-bench-loop-{}-{name}-{k}-{n}-{updates_per_step}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    c.run.out_dir = dir.clone();
    let members = (0..k)
        .map(|i| {
            let mut m = psac::sac::config::member(&c);
            m.seed = i as u64;
            m
        })
        .collect();
    let result = (|| {
        let run = psac::run::Run::resolve(c)?;
        let mut t = psac::train::Trainer::open_members(run, members, backend, false, None)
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
pub fn bench_engine(gpu: &Backend, config: &Config, quick: bool) -> Result<EngineBench, String> {
    let ctx = gpu
        .context()
        .ok_or("the engine bench needs an adapter (the GPU path)")?;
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
    let cpu = Backend::Cpu;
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
        training.push(bench_loop(config, gpu, k, n, 1, steps_for(n))?);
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
