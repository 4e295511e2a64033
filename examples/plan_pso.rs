//! Plan the paper scenario with the particle swarm on the CPU and print the path:
//! `cargo run --example plan_pso`.

#[global_allocator]
static ALLOCATOR: psac::Allocator = mimalloc::MiMalloc;

use psac::config::Config;
use psac::problem::Problem;
use psac::Backend;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let config = Config::load(None, &[])?; // configs/paper.toml's values
    let problem = Problem::resolve(&config)?;
    let backend = Backend::Cpu;
    let report = psac::plan::swarm::plan(&config, &problem, &backend, |_| {})?;
    let plan = &report.plans[0];
    let scenario = &problem.scenarios[plan.scenario];
    let path = psac::plan::swarm::waypoints(
        &problem.fitness_for(scenario),
        &plan.x,
        config.env.step_size,
    );
    println!("f = {:.4}, {} waypoints:", plan.f, path.len());
    for q in &path {
        let q: Vec<String> = q.iter().map(|x| format!("{x:.4}")).collect();
        println!("  [{}]", q.join(", "));
    }
    Ok(())
}
