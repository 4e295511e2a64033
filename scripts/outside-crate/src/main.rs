//! psac as a library in a program with its own global allocator: steps the paper env with the
//! straight-to-goal policy and prints how the episodes end.

use psac::config::Config;
use psac::env::EnvSetup;
use psac::problem::Problem;

#[global_allocator]
static ALLOCATOR: std::alloc::System = std::alloc::System;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let config = Config::load(None, &["env.num_envs=8".into()])?;
    let problem = Problem::resolve(&config)?;
    let backend = psac::Backend::Cpu;
    let setup = EnvSetup::new(&config, &problem, config.env.num_envs);
    let mut env = psac::env::open(setup, config.env.cpu_engine, &backend)?;
    let mut obs = env.observations();
    let mut ended = 0;
    for _ in 0..config.env.max_episode_steps {
        let a: Vec<[f32; 6]> = (0..env.num_envs())
            .map(|i| {
                std::array::from_fn(|j| {
                    ((obs[i][12 + j] - obs[i][j]) as f64 / config.env.step_size).clamp(-1.0, 1.0)
                        as f32
                })
            })
            .collect();
        let step = env.step(&a);
        ended += step.episode.iter().flatten().count();
        obs = step.obs;
    }
    println!(
        "psac {} outside its workspace, system allocator: {ended} episodes ended",
        env!("CARGO_PKG_VERSION")
    );
    Ok(())
}
