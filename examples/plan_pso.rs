//! Plan the paper scenario with the particle swarm on the CPU and print the path:
//! `cargo run --example plan_pso`.

#[global_allocator]
static ALLOCATOR: psac::Allocator = mimalloc::MiMalloc;

use psac::config::Config;
use psac::run::Run;
use psac::Backend;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let config = Config::load(None, &[])?; // configs/paper.toml's values
    let run = Run::resolve(config)?; // the scenario, the arm, the swarm's constants
    let problem = &run.problem;
    let report = psac::plan::swarm::plan(problem, run.swarms(), &Backend::Cpu, |_| {})?;
    let plan = &report.plans[0];
    let scenario = &problem.scenarios[plan.scenario];
    let path =
        psac::plan::swarm::waypoints(&problem.fitness_for(scenario), &plan.x, run.env.step_size);
    println!("f = {:.4}, {} waypoints:", plan.f, path.len());
    for q in &path {
        let q: Vec<String> = q.iter().map(|x| format!("{x:.4}")).collect();
        println!("  [{}]", q.join(", "));
    }
    Ok(())
}
