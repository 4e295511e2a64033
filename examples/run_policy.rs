//! Load the exported P-SAC policy of docs/results/paper and run it (its mean action) on the
//! paper scenario: `cargo run --example run_policy [POLICY.safetensors]`.

#[global_allocator]
static ALLOCATOR: psac::Allocator = mimalloc::MiMalloc;

use psac::config::Config;
use psac::run::Run;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args().nth(1).unwrap_or_else(|| {
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/docs/results/paper/psac.safetensors"
        )
        .into()
    });
    let base = Config::load(None, &[])?;
    let (config, policy) = psac::train::policy::load_for(path.as_ref(), &base)?;
    let run = Run::resolve(config)?;
    let report = psac::train::eval::evaluate(&run, &policy, 1)?;
    println!(
        "{path}: success {:.0}%, collision {:.0}%, return {:.2}, path length {:.3} rad",
        100.0 * report.success_rate,
        100.0 * report.collision_rate,
        report.mean_return,
        report.mean_path_length
    );
    Ok(())
}
