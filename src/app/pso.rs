//! `psac pso` (the swarm's collision-free plans, a swarm per scenario) and `psac rollout` (a
//! fixed policy in the vectorised environment).

use super::{emit, progress_bar};
use crate::app::args::Device;
use crate::app::args::{ConfigArgs, DeviceArgs};
use crate::app::error::{Error, InputError};
use psac::model::JOINTS;
use psac::run::Run;
use std::path::{Path, PathBuf};

/// `psac pso`: plans every scenario, writes the outputs to run.out_dir and prints the plans.
pub fn pso(
    config: &ConfigArgs,
    scenarios: Option<usize>,
    out: Option<PathBuf>,
    device: &DeviceArgs,
) -> Result<(), Error> {
    let mut args = config.clone();
    if let Some(n) = scenarios {
        args.set.push(format!("scenario.count={n}"));
    }
    if let Some(dir) = &out {
        args.set.push(format!(
            "run.out_dir={}",
            toml::Value::String(dir.display().to_string())
        ));
    }
    let config = args.load()?;
    psac::train::lock::refuse_run_dir("--out", &config.run.out_dir)?;
    let run = Run::resolve(config.clone())?;
    let backend = device.backend_for(Device::Auto, [&config])?;
    let bar = progress_bar(config.pso.iterations as u64, "pso");
    let report = psac::plan::swarm::plan(&run.problem, run.swarms(), &backend, |p| {
        bar.set_position(p.iteration as u64);
        bar.set_message(format!(
            "best f {:.5}  feasible {:.1}%",
            p.best_f,
            100.0 * p.feasible_fraction
        ));
    })?;
    bar.finish_and_clear();
    let dir = &config.run.out_dir;
    psac::plan::swarm::write_outputs(dir, &run, &report).map_err(Error::failed)?;
    println!(
        "planned {} scenario(s) on {}: {} iterations, {} evaluations in {:.2} s ({:.3e} evaluations/s), {} rejected draws",
        report.scenarios, report.adapter, report.iterations, report.evaluations, report.wall_s, report.evaluations_per_s, report.rejections
    );
    println!(
        "{:>8}  {:>12}  {:>5}  {:>10}  {:>10}  {:>13}",
        "scenario", "f", "f_ob", "sum_dθ", "dL_cm", "clearance_cm"
    );
    for p in report.plans.iter().take(10) {
        println!(
            "{:>8}  {:>12.6}  {:>5}  {:>10.4}  {:>10.3}  {:>13.4}",
            p.scenario, p.f, p.f_ob, p.sum_dtheta, p.d_l, p.min_clearance
        );
    }
    if report.plans.len() > 10 {
        println!("     ...  ({} more in pso.json)", report.plans.len() - 10);
    }
    println!(
        "collision-free: {}/{}; wrote {}",
        report.collision_free,
        report.scenarios,
        dir.display()
    );
    Ok(())
}

/// `psac rollout`: runs `policy` in the vectorised env and reports how its episodes end.
pub fn rollout(
    config: &ConfigArgs,
    policy: crate::app::rollout::Policy,
    envs: Option<usize>,
    steps: Option<usize>,
    device: &DeviceArgs,
    json: bool,
    trace: Option<&Path>,
) -> Result<(), Error> {
    if steps == Some(0) {
        return Err(InputError::new("--steps", 0, "a rollout needs at least 1 vector step").into());
    }
    let mut args = config.clone();
    if let Some(n) = envs {
        args.set.push(format!("env.num_envs={n}"));
    }
    let config = args.load()?;
    let run = Run::resolve(config.clone())?;
    let (problem, setup) = (&run.problem, &run.env);
    let backend = device.backend_for(Device::Auto, [&config])?;
    let plans: Vec<Vec<[f64; JOINTS]>> = if policy == crate::app::rollout::Policy::Pso {
        let report = psac::plan::swarm::plan(problem, run.swarms(), &backend, |_| {})?;
        report
            .plans
            .iter()
            .zip(&problem.scenarios)
            .map(|(p, s)| {
                psac::plan::swarm::waypoints(&problem.fitness_for(s), &p.x, config.env.step_size)
            })
            .collect()
    } else {
        Vec::new()
    };
    let steps = steps.unwrap_or(config.env.max_episode_steps);
    let mut env = psac::env::open(setup.clone(), config.env.cpu_engine, &backend)?;
    let mut trace = match trace {
        Some(dir) => Some(
            crate::app::rollout::Trace::create(dir, steps, env.num_envs(), env.obs_width())
                .map_err(|e| InputError::about("--trace", e.to_string()))?,
        ),
        None => None,
    };
    let report = crate::app::rollout::rollout(
        env.as_mut(),
        policy,
        steps,
        config.run.seed,
        &plans,
        setup,
        trace.as_mut(),
    )
    .map_err(|e| Error::failed(format!("--trace: {e}")))?;
    if let Some(t) = trace {
        t.finish()
            .map_err(|e| Error::failed(format!("--trace: {e}")))?;
    }
    emit(json, &report, report.table());
    Ok(())
}
