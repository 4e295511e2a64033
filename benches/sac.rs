//! Criterion: one SAC update on burn flex (the CPU learner) at the config's sizes (hidden
//! 128×256×128) for batch 256 and 500, K = 1, with the statistics read back as a training loop
//! does. `cargo bench --workspace --bench sac`; `psac bench sac --peer` prints the same rates
//! beside the PyTorch peer (`benches/peers/sac_torch.py`) measured in the same run.

#[global_allocator]
static ALLOCATOR: psac::Allocator = mimalloc::MiMalloc;

use burn::tensor::Device;
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use psac::config::Config;
use psac::sac::bench_learner;
use std::time::Duration;

fn sac(c: &mut Criterion) {
    let config = Config::load(None, &[]).unwrap();
    let mut g = c.benchmark_group("sac_update_flex");
    for batch in [256usize, 500] {
        let (mut learner, data, noise) = bench_learner(&config, 1, batch, &Device::flex());
        g.throughput(Throughput::Elements(1));
        g.bench_function(BenchmarkId::new("k1", batch), |b| {
            b.iter(|| learner.update(&data, &noise).into_data())
        });
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(Duration::from_secs(5));
    targets = sac
}
criterion_main!(benches);
