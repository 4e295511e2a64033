//! Criterion: each kernel (upload + dispatch + read-back) beside the rayon float32 CPU path
//! and the vectorised CPU engine (`psac::simd`, on the best instruction set this CPU runs) at
//! several batch sizes. `cargo bench --bench kernels`; `psac bench kernels` prints the same
//! comparison as a table or JSON. Adapter: PSAC_ADAPTER (default: best GPU, else software).

#[global_allocator]
static ALLOCATOR: psac::Allocator = mimalloc::MiMalloc;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use psac::config::Config;
use psac::gpu::GpuContext;
use psac::kernels::cpu;
use psac::kernels::sextic_fitness::ScenarioSet;
use psac::kernels::{ClearanceKernel, FkKernel, GpuWire, SexticFitnessKernel};
use psac::model::DIMS;
use psac::model::{JOINTS, V3};
use rand::{Rng, SeedableRng};
use std::time::Duration;

fn kernels(c: &mut Criterion) {
    let ctx = GpuContext::from_env().expect("a wgpu adapter");
    eprintln!("adapter: {}", ctx.summary);
    let config = Config::load(None, &[]).unwrap();
    let robot = config.robot_model();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let fk = FkKernel::new(&ctx);
    let clearance = ClearanceKernel::new(&ctx);
    let fitness = SexticFitnessKernel::new(&ctx);
    let wires = config.wires();
    let gpu_wires: Vec<GpuWire> = wires
        .iter()
        .map(|w| GpuWire::new(w, config.robot.link_radius, config.scenario.safety_margin))
        .collect();

    let sizes = [10_000usize, 1_000_000];
    let qs: Vec<Vec<[f32; JOINTS]>> = sizes
        .iter()
        .map(|&n| {
            (0..n)
                .map(|_| std::array::from_fn(|_| rng.random_range(-6.0..6.0)))
                .collect()
        })
        .collect();
    let mut g = c.benchmark_group("fk");
    for q in &qs {
        g.throughput(Throughput::Elements(q.len() as u64));
        g.bench_with_input(BenchmarkId::new("gpu", q.len()), q, |b, q| {
            b.iter(|| fk.run(&ctx, &robot, q))
        });
        g.bench_with_input(BenchmarkId::new("cpu_f32", q.len()), q, |b, q| {
            b.iter(|| cpu::fk_batch(&robot, q))
        });
        let dh = psac::simd::DhLanes::new(&robot);
        let mut packed = psac::simd::FkBatch::pack(q);
        let isa = psac::simd::Isa::detect();
        g.bench_function(BenchmarkId::new("cpu_simd", q.len()), |b| {
            b.iter(|| psac::simd::fk::fk(isa, &dh, &mut packed))
        });
    }
    g.finish();

    let mut g = c.benchmark_group("clearance");
    for q in &qs {
        let points = fk.run(&ctx, &robot, q);
        let cpu_points: Vec<[V3<f32>; JOINTS + 1]> = points
            .iter()
            .map(|p| p.map(|c| V3::new(c[0], c[1], c[2])))
            .collect();
        g.throughput(Throughput::Elements(
            (q.len() * JOINTS * wires.len()) as u64,
        ));
        g.bench_with_input(BenchmarkId::new("gpu", q.len()), &points, |b, p| {
            b.iter(|| clearance.run(&ctx, p, &gpu_wires))
        });
        g.bench_with_input(BenchmarkId::new("cpu_f32", q.len()), &cpu_points, |b, p| {
            b.iter(|| {
                cpu::clearance_batch(
                    p,
                    &wires,
                    config.robot.link_radius,
                    config.scenario.safety_margin,
                )
            })
        });
    }
    g.finish();

    let params = config.fitness_params();
    let set = ScenarioSet::new(std::slice::from_ref(&params)).unwrap();
    let mut g = c.benchmark_group("sextic_fitness");
    for n in [2_000usize, 20_000] {
        let x: Vec<[f32; DIMS]> = (0..n)
            .map(|_| {
                let mut x: [f32; DIMS] = std::array::from_fn(|_| rng.random_range(-0.0128..0.0128));
                x[JOINTS] = rng.random_range(2.0..5.0);
                x
            })
            .collect();
        let idx = vec![0u32; n];
        g.throughput(Throughput::Elements(n as u64));
        g.bench_with_input(BenchmarkId::new("gpu", n), &x, |b, x| {
            b.iter(|| fitness.run(&ctx, &set, x, &idx).unwrap())
        });
        g.bench_with_input(BenchmarkId::new("cpu_f32", n), &x, |b, x| {
            b.iter(|| cpu::fitness_batch(std::slice::from_ref(&params), x, &idx))
        });
        let fast = [psac::simd::FitnessScenario::new(&params)];
        let batch = psac::simd::FitnessBatch {
            scenarios: &fast,
            population: n,
        };
        let mut f = vec![0.0; n];
        let isa = psac::simd::Isa::detect();
        g.bench_with_input(BenchmarkId::new("cpu_simd", n), &x, |b, x| {
            b.iter(|| batch.evaluate(isa, x, &mut f))
        });
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10).measurement_time(Duration::from_secs(3)).warm_up_time(Duration::from_secs(1));
    targets = kernels
}
criterion_main!(benches);
