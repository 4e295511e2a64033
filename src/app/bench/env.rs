//! `psac bench env`: env-steps/s of the device env (actions resident, and with host I/O every
//! step) beside the CPU twin, at each instance count.

use super::{time_it, uniform};
use crate::config::Config;
use crate::gpu::{AdapterSummary, GpuContext};
use crate::model::JOINTS;
use serde::Serialize;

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
    let problem = crate::problem::Problem::resolve(config)?;
    for &n in sizes {
        let setup = EnvSetup::new(config, &problem, n);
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
