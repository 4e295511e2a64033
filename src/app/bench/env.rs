//! `psac bench env`: env-steps/s of the device env (actions resident, and with host I/O every
//! step) beside the CPU twin, at each instance count.

use super::{time_it, uniform};
use psac::config::Config;
use psac::gpu::{AdapterSummary, GpuContext};
use psac::model::JOINTS;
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
    /// The vectorised CPU env (`psac::env::simd`, float32), its results written into the
    /// step batch the caller keeps: env-steps/s.
    pub cpu_simd_steps_per_s: f64,
    /// cpu_simd / cpu.
    pub simd_over_f64: f64,
    /// The vectorised env's GFLOP/s by the counted FLOP model.
    pub simd_gflops: f64,
}

/// `psac bench env`.
#[derive(Debug, Clone, Serialize)]
pub struct EnvReport {
    /// The device adapter.
    pub adapter: AdapterSummary,
    /// rayon threads of the CPU twin.
    pub cpu_threads: usize,
    /// The vectorised env's instruction set.
    pub simd_isa: &'static str,
    /// This machine's measured float32 FMA peak on its widest target (GFLOP/s).
    pub peak_gflops: f64,
    /// Rows by instance count.
    pub rows: Vec<EnvRow>,
    /// The JAX and numpy peers in the same invocation (`--peer`).
    pub peers: Option<super::peers::PeerReport>,
}

/// Env-steps/s at each instance count on the device and on the CPU twin (random actions,
/// the config's scenarios).
pub fn bench_env(ctx: &GpuContext, config: &Config, sizes: &[usize]) -> Result<EnvReport, String> {
    use psac::env::gpu::GpuEnv;
    use psac::env::{cpu::CpuEnv, EnvSetup, VecEnv};
    let mut seed = config.run.seed;
    let mut rows = Vec::new();
    let problem = psac::problem::Problem::resolve(config)?;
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
        let mut cpu = CpuEnv::new(setup.clone());
        let c = time_it(|| drop(cpu.step(&actions)));
        let mut fast = psac::env::simd::SimdEnv::new(setup).map_err(|e| e.to_string())?;
        let mut out = psac::env::StepBatch::empty(fast.obs_width());
        let reps = (262_144 / n).clamp(1, 64);
        let f = time_it(|| {
            for _ in 0..reps {
                fast.step_into(&actions, &mut out)
            }
        }) / reps as f64;
        rows.push(EnvRow {
            n,
            gpu_resident_steps_per_s: n as f64 / resident,
            gpu_host_io_steps_per_s: n as f64 / host,
            cpu_steps_per_s: n as f64 / c,
            gpu_resident_over_cpu: c / resident,
            cpu_simd_steps_per_s: n as f64 / f,
            simd_over_f64: c / f,
            simd_gflops: n as f64 / f * fast.flops() / 1e9,
        });
    }
    let isa = psac::simd::Isa::detect();
    Ok(EnvReport {
        adapter: ctx.summary.clone(),
        cpu_threads: rayon::current_num_threads(),
        simd_isa: isa.name(),
        peak_gflops: psac::simd::flops::measured_peak(psac::simd::Isa::available()[0], 0.5),
        rows,
        peers: None,
    })
}

impl EnvReport {
    /// As a text table.
    pub fn table(&self) -> String {
        let mut s = format!(
            "adapter: {}\nCPU twin: rayon float64, {} threads; vectorised CPU env: {}, float32, \
             measured FMA peak (widest target) {:.0} GFLOP/s\n\n{:>7} {:>14} {:>14} {:>14} {:>14} {:>8} {:>9} {:>8} {:>6}\n",
            self.adapter, self.cpu_threads, self.simd_isa, self.peak_gflops, "N", "GPU resid./s",
            "GPU host I/O/s", "CPU f64/s", "CPU simd/s", "GPU/f64", "simd/f64", "GFLOP/s", "%peak"
        );
        for r in &self.rows {
            s += &format!(
                "{:>7} {:>14.4e} {:>14.4e} {:>14.4e} {:>14.4e} {:>8.2} {:>9.1} {:>8.1} {:>6.1}\n",
                r.n,
                r.gpu_resident_steps_per_s,
                r.gpu_host_io_steps_per_s,
                r.cpu_steps_per_s,
                r.cpu_simd_steps_per_s,
                r.gpu_resident_over_cpu,
                r.simd_over_f64,
                r.simd_gflops,
                100.0 * r.simd_gflops / self.peak_gflops
            );
        }
        if let Some(p) = &self.peers {
            s += &p.table();
        }
        s
    }
}
