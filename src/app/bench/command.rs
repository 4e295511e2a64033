//! `psac bench [PART]` on the command line: the sizes each part measures (`--quick`: fewer,
//! smaller ones), the PyTorch peer under `--peer`, and the report as a table or JSON.

use crate::app::args::Device;
use crate::app::args::{open_context, BenchWhat, ConfigArgs};
use crate::app::error::{Error, InputError};
use psac::gpu::device::Backend;

/// `psac bench [PART]`: loads the config, opens the adapter, measures and prints.
pub fn run(
    what: Option<BenchWhat>,
    json: bool,
    quick: bool,
    peer: bool,
    adapter: Option<&str>,
    scenarios: Option<usize>,
    config: ConfigArgs,
) -> Result<(), Error> {
    let mut args = config;
    if what == Some(BenchWhat::Pso) {
        args.set.push(format!(
            "scenario.count={}",
            scenarios.unwrap_or(if quick { 10 } else { 100 })
        ));
        if quick {
            args.set.push("pso.iterations=10".into());
        }
    }
    let config = args.load()?;
    let part_peers = |part: super::peers::PeerPart| -> Result<_, Error> {
        if !peer {
            return Ok(None);
        }
        super::peers::bench_peers(&config, part, quick)
            .map(Some)
            .map_err(|m| InputError::about("psac bench --peer", m).into())
    };
    let gpu = Backend::Gpu(open_context(Device::Gpu, adapter)?);
    let ctx = gpu.context().expect("the GPU path");
    // The CPU learner beside the PyTorch peer, at the config's batch and at 256.
    let run_peer = || {
        let mut batches = vec![config.sac.batch_size];
        if config.sac.batch_size != 256 {
            batches.push(256);
        }
        eprintln!("measuring the CPU learner beside the PyTorch peer ...");
        super::sac::bench_peer(&config, &batches, if quick { 30 } else { 100 })
    };
    // The peer first: once burn's wgpu device exists (the adapter's learner rows), cubecl's
    // device-server threads wake every 150 µs for the rest of the process, about a quarter
    // of a core on a 2-core machine, and the CPU learner's rounds would pay for it.
    let sac_peer = matches!(what, None | Some(BenchWhat::Sac));
    let peer_report = (peer && sac_peer).then(run_peer);
    match what {
        None => {
            eprintln!("measuring kernels, env, batched learners and the training loop ...");
            let mut report = super::bench_engine(&gpu, &config, quick)
                .map_err(|m| InputError::about("psac bench", m))?;
            report.sac.peer = peer_report;
            emit(json, &report, report.table(), &gpu);
        }
        Some(BenchWhat::Sac) => {
            let (ks, reps): (&[usize], usize) = if quick {
                (&[1, 8], 3)
            } else {
                (&[1, 8, 32], 7)
            };
            let mut report = super::bench_sac(&config, ks, Some(ctx), reps)
                .map_err(|m| InputError::about("psac bench", m))?;
            report.peer = peer_report;
            emit(json, &report, report.table(), &gpu);
        }
        Some(BenchWhat::Env) => {
            let sizes: &[usize] = if quick {
                &[64, 16_384]
            } else {
                &[1, 64, 1024, 16_384, 65_536]
            };
            let mut report = super::bench_env(ctx, &config, sizes)
                .map_err(|m| InputError::about("psac bench", m))?;
            report.peers = part_peers(super::peers::PeerPart::Env)?;
            emit(json, &report, report.table(), &gpu);
        }
        Some(BenchWhat::Pso) => {
            let mut report = super::bench_pso(ctx, &config, quick)
                .map_err(|m| InputError::about("psac bench", m))?;
            report.peers = part_peers(super::peers::PeerPart::Pso)?;
            emit(json, &report, report.table(), &gpu);
        }
        Some(BenchWhat::Kernels) => {
            let (configs, particles): (&[usize], &[usize]) = if quick {
                (&[1_000, 100_000], &[200, 20_000])
            } else {
                (
                    &[1_000, 10_000, 100_000, 1_000_000],
                    &[200, 2_000, 20_000, 200_000],
                )
            };
            let mut report = super::bench_kernels(ctx, &config, configs, particles);
            report.peers = part_peers(super::peers::PeerPart::Kernels)?;
            emit(json, &report, report.table(), &gpu);
        }
    }
    Ok(())
}

/// The report as JSON with `"provenance"` (the build, the CPU, the adapter measured beside
/// the CPU, the threads), or its table.
fn emit(json: bool, report: &impl serde::Serialize, table: String, gpu: &Backend) {
    if json {
        let mut v = serde_json::to_value(report).expect("plain data");
        if let Some(o) = v.as_object_mut() {
            o.insert(
                "provenance".into(),
                psac::files::provenance::Provenance::here(&gpu.describe()).json(),
            );
        }
        println!("{}", serde_json::to_string_pretty(&v).expect("plain data"));
    } else {
        print!("{table}");
    }
}
