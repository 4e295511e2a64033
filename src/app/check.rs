//! `psac check` (the resolved config, and the per-link clearance at start and goal), `psac fk`
//! (the joint origins of one configuration) and `psac model` (JSON lines through the float64
//! model or the kernels).

use super::jsonl;
use crate::app::args::Device;
use crate::app::args::{open_context, ConfigArgs, DeviceArgs};
use crate::app::error::{Error, InputError};
use psac::config::Config;
use psac::model::{self, JOINTS};

/// `psac check`: prints the resolved config and the clearance of every link at start and goal.
pub fn check(config: &Config) -> Result<(), Error> {
    println!("# resolved config");
    print!("{}", config.to_toml());
    println!();
    let robot = config.robot_model();
    let wires = config.wires();
    for (name, q) in [("start", config.start()), ("goal", config.goal())] {
        let c = model::link_clearance(
            &robot.joint_points(&q),
            &wires,
            config.robot.link_radius,
            config.scenario.safety_margin,
        );
        println!("# per-link clearance at {name} q = {q:?}");
        println!(
            "{:>4}  {:>12}  {:>12}  {:>12}  {:>6}",
            "link", "distance_cm", "threshold_cm", "margin_cm", "wire"
        );
        for i in 0..JOINTS {
            match c.nearest_wire[i] {
                Some(w) => {
                    let threshold =
                        config.robot.link_radius + wires[w].radius + config.scenario.safety_margin;
                    println!(
                        "{:>4}  {:>12.4}  {:>12.4}  {:>12.4}  {:>6}",
                        i + 1,
                        c.distance[i],
                        threshold,
                        c.margin[i],
                        w
                    );
                }
                None => println!(
                    "{:>4}  {:>12}  {:>12}  {:>12}  {:>6}",
                    i + 1,
                    "-",
                    "-",
                    "-",
                    "none"
                ),
            }
        }
        println!();
    }
    println!("ok: config is valid; start and goal are collision-free");
    Ok(())
}

/// `psac fk --q ...`: prints the 7 joint origins of `q`.
pub fn fk(config: &Config, q: &[f64]) -> Result<(), Error> {
    let q = crate::app::args::joint_angles("--q", q)?;
    println!(
        "{:>6}  {:>14}  {:>14}  {:>14}",
        "point", "x_cm", "y_cm", "z_cm"
    );
    for (i, p) in config.robot_model().joint_points(&q).iter().enumerate() {
        println!(
            "{:>6}  {:>14.6}  {:>14.6}  {:>14.6}",
            format!("p{i}"),
            p.x,
            p.y,
            p.z
        );
    }
    Ok(())
}

/// `psac model OP`: JSON lines from stdin to stdout, on the float64 model (`--device cpu`,
/// the default) or the kernels in batched launches (65 536 lines each).
pub fn model(op: jsonl::Op, device: &DeviceArgs, config: &ConfigArgs) -> Result<(), Error> {
    let config = config.load()?;
    let stdin = std::io::stdin().lock();
    let stdout = std::io::BufWriter::new(std::io::stdout().lock());
    if device.device_or(Device::Cpu) == Device::Cpu {
        jsonl::run(op, &config, stdin, stdout)?;
    } else {
        if !op.has_kernel() {
            return Err(InputError::about(
                format!("`psac model {}`", op.name()),
                "has no GPU kernel (kernels: fk, segdist, fitness, reward); use --device cpu",
            )
            .into());
        }
        let ctx = open_context(device.device_or(Device::Cpu), device.adapter())?;
        jsonl::run_gpu(op, &config, &ctx, stdin, stdout)?;
    }
    Ok(())
}
