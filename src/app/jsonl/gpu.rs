//! `psac model <op> --device gpu`: the valid lines in batched kernel launches of up to
//! [`LAUNCH_LINES`] lines (fk, segdist, fitness; reward through the env kernel), the results
//! in input order.

use super::check::{
    distance, duration, finite, finite_all, fitness_value, fits_f32, text, wire_values, F32,
};
use super::input::{
    line_fitness_params, line_wires, parse_line, FitnessIn, FitnessOut, FkIn, RewardIn, SegdistIn,
};
use super::{lines, Op};
use psac::config::Config;
use psac::kernels::{sextic_fitness::ScenarioSet, FkKernel, SegdistKernel, SexticFitnessKernel};
use psac::model::{self, JOINTS};
use serde_json::{json, Value};
use std::io::{BufRead, Write};

/// Lines evaluated per kernel launch: stdin is read and answered this many lines at a time,
/// so an endless or huge stream holds a bounded amount of memory (at most this many lines of
/// at most 1 MiB each, and their results) and its answers come as it goes.
pub const LAUNCH_LINES: usize = 1 << 16;

/// Reads the lines `LAUNCH_LINES` at a time, evaluates the valid ones of each such chunk in
/// one batched kernel launch on `ctx`, and writes one result line per input line, in order,
/// flushed after each chunk (`psac model <op> --device gpu`).
pub fn run_gpu(
    op: Op,
    config: &Config,
    ctx: &psac::gpu::GpuContext,
    input: impl BufRead,
    mut output: impl Write,
) -> std::io::Result<()> {
    let mut input = lines(input);
    loop {
        // A line that is not UTF-8 keeps its place as an error, like one that does not parse.
        let chunk: Vec<Result<String, String>> = input
            .by_ref()
            .take(LAUNCH_LINES)
            .collect::<Result<_, _>>()?;
        if chunk.is_empty() {
            return Ok(());
        }
        launch(op, config, ctx, &chunk, &mut output)?;
        output.flush()?;
    }
}

/// One chunk of [`run_gpu`]: `lines` evaluated in one launch per op, a result line each.
fn launch(
    op: Op,
    config: &Config,
    ctx: &psac::gpu::GpuContext,
    lines: &[Result<String, String>],
    output: &mut impl Write,
) -> std::io::Result<()> {
    let mut results: Vec<Result<Value, String>> = Vec::with_capacity(lines.len());
    match op {
        Op::Fk => launch_fk(config, ctx, lines, &mut results)?,
        Op::Segdist => launch_segdist(ctx, lines, &mut results)?,
        Op::Fitness => launch_fitness(config, ctx, lines, &mut results)?,
        Op::Reward => launch_reward(config, ctx, lines, &mut results)?,
        Op::Sextic => {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                "`psac model sextic` has no GPU kernel: use --device cpu",
            ));
        }
    }
    for r in results {
        let value = r.unwrap_or_else(|e| json!({ "error": e }));
        writeln!(output, "{value}")?;
    }
    output.flush()
}

/// `n` as a launch's item count.
fn count(n: usize) -> std::io::Result<u32> {
    u32::try_from(n).map_err(|_| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!("{n} lines: at most {} fit one kernel launch", u32::MAX),
        )
    })
}

/// `psac model fk --device gpu`: one launch of the kernel over the valid lines of
/// `lines`, a result (or the line's error) per line into `results`.
fn launch_fk(
    config: &Config,
    ctx: &psac::gpu::GpuContext,
    lines: &[Result<String, String>],
    results: &mut Vec<Result<Value, String>>,
) -> std::io::Result<()> {
    let parsed: Vec<Result<FkIn, String>> = lines
        .iter()
        .map(|l| {
            let i: FkIn = parse_line(text(l)?)?;
            fits_f32("q", &i.q)?;
            Ok(i)
        })
        .collect();
    let q: Vec<[f32; JOINTS]> = parsed
        .iter()
        .flatten()
        .map(|i| i.q.map(|x| x as f32))
        .collect();
    let mut out = FkKernel::new(ctx)
        .run(ctx, &config.robot_model(), &q)
        .into_iter();
    for p in parsed {
        results.push(p.and_then(|_| {
            let pts = out.next().expect("one result per valid line");
            let pts: Vec<[f64; 3]> = pts.iter().map(|p| p.map(f64::from)).collect();
            for (k, p) in pts.iter().enumerate() {
                finite_all(&format!("points[{k}]"), p, F32)?;
            }
            Ok(json!({ "points": pts }))
        }));
    }
    Ok(())
}

/// `psac model segdist --device gpu`: one launch of the kernel over the valid lines of
/// `lines`, a result (or the line's error) per line into `results`.
fn launch_segdist(
    ctx: &psac::gpu::GpuContext,
    lines: &[Result<String, String>],
    results: &mut Vec<Result<Value, String>>,
) -> std::io::Result<()> {
    let parsed: Vec<Result<SegdistIn, String>> = lines
        .iter()
        .map(|l| {
            let i: SegdistIn = parse_line(text(l)?)?;
            for (name, p) in [("p1", i.p1), ("q1", i.q1), ("p2", i.p2), ("q2", i.q2)] {
                super::check::coordinates(name, &p)?;
                fits_f32(name, &p)?;
            }
            Ok(i)
        })
        .collect();
    let pairs: Vec<[[f32; 3]; 4]> = parsed
        .iter()
        .flatten()
        .map(|i| [i.p1, i.q1, i.p2, i.q2].map(|p| p.map(|x| x as f32)))
        .collect();
    let mut out = SegdistKernel::new(ctx).run(ctx, &pairs).into_iter();
    for p in parsed {
        results.push(p.and_then(|_| {
            let d = out.next().expect("one result per valid line") as f64;
            finite("distance", d, F32)?;
            Ok(json!({ "distance": d }))
        }));
    }
    Ok(())
}

/// `psac model fitness --device gpu`: one launch of the kernel over the valid lines of
/// `lines`, a result (or the line's error) per line into `results`.
fn launch_fitness(
    config: &Config,
    ctx: &psac::gpu::GpuContext,
    lines: &[Result<String, String>],
    results: &mut Vec<Result<Value, String>>,
) -> std::io::Result<()> {
    let parsed: Vec<Result<(FitnessIn, model::FitnessParams), String>> = lines
        .iter()
        .map(|l| {
            let i: FitnessIn = parse_line(text(l)?)?;
            fits_f32("x", &i.x)?;
            duration("x[6] = T", i.x[JOINTS], true)?;
            fits_f32("q_s", &i.q_s.unwrap_or_default())?;
            fits_f32("q_g", &i.q_g.unwrap_or_default())?;
            fits_f32("wires", &wire_values(&i.wires))?;
            let p = line_fitness_params(config, &i)?;
            Ok((i, p))
        })
        .collect();
    let valid: Vec<&(FitnessIn, model::FitnessParams)> = parsed.iter().flatten().collect();
    let mut out = if valid.is_empty() {
        Vec::new().into_iter()
    } else {
        // One scenario per line (its own start, goal and wires), one dispatch for all.
        let scenarios: Vec<model::FitnessParams> = valid.iter().map(|(_, p)| p.clone()).collect();
        let set = ScenarioSet::new(&scenarios).map_err(std::io::Error::other)?;
        let x: Vec<[f32; JOINTS + 1]> = valid.iter().map(|(i, _)| i.x.map(|v| v as f32)).collect();
        let idx: Vec<u32> = (0..count(x.len())?).collect();
        SexticFitnessKernel::new(ctx)
            .run(ctx, &set, &x, &idx)
            .map_err(std::io::Error::other)?
            .into_iter()
    };
    for p in parsed {
        results.push(p.and_then(|(_, params)| {
            let r = out.next().expect("one result per valid line").result();
            let out = FitnessOut {
                f_ob: r.f_ob,
                dtheta: r.dtheta.map(f64::from),
                sum_dtheta: r.sum_dtheta as f64,
                d_l: r.path_length as f64,
                f: r.f as f64,
                min_clearance: r.min_clearance as f64,
            };
            fitness_value(out, &params, F32)
        }));
    }
    Ok(())
}

/// `psac model reward --device gpu`: one launch of the kernel over the valid lines of
/// `lines`, a result (or the line's error) per line into `results`.
fn launch_reward(
    config: &Config,
    ctx: &psac::gpu::GpuContext,
    lines: &[Result<String, String>],
    results: &mut Vec<Result<Value, String>>,
) -> std::io::Result<()> {
    // Through the env kernel: one instance per line, started at q_l, stepped with the
    // action q − q_l at α_s = 1 (no clipping, no time limit, no distance cap).
    use psac::env::{EnvSetup, VecEnv};
    use psac::problem::scenario::Scenario;
    let parsed: Vec<Result<(RewardIn, Scenario), String>> = lines
        .iter()
        .map(|l| {
            let i: RewardIn = parse_line(text(l)?)?;
            fits_f32("q_l", &i.q_l)?;
            fits_f32("q", &i.q)?;
            fits_f32("q_g", &i.q_g.unwrap_or_default())?;
            fits_f32("wires", &wire_values(&i.wires))?;
            let action: Vec<f64> = (0..JOINTS).map(|j| i.q[j] - i.q_l[j]).collect();
            fits_f32("q - q_l", &action)?;
            let s = Scenario {
                start: i.q_l,
                goal: i.q_g.unwrap_or_else(|| config.goal()),
                wires: line_wires(config, &i.wires)?,
            };
            Ok((i, s))
        })
        .collect();
    let valid: Vec<&(RewardIn, Scenario)> = parsed.iter().flatten().collect();
    let mut out = if valid.is_empty() {
        Vec::new().into_iter()
    } else {
        let setup = EnvSetup {
            reward: config.reward_params(),
            step_size: 1.0,
            action_limit: f32::MAX as f64,
            shield_margin: 0.0,
            shield: psac::config::Shield::Tightest,
            max_steps: u32::MAX,
            distance_cap: f32::MAX as f64,
            observation: psac::model::Observation::Paper,
            scenarios: valid.iter().map(|(_, s)| s.clone()).collect(),
            scenario_of: (0..count(valid.len())?).collect(),
            scenario_stride: 0,
            start_noise: 0.0,
            noise_seed: 0,
        };
        let actions: Vec<[f32; JOINTS]> = valid
            .iter()
            .map(|(i, _)| std::array::from_fn(|j| (i.q[j] - i.q_l[j]) as f32))
            .collect();
        let mut env = psac::env::gpu::GpuEnv::new(ctx, setup).map_err(std::io::Error::other)?;
        let b = env.step(&actions);
        let rows: Vec<Result<Value, String>> = (0..valid.len())
            .map(|k| {
                let d: Vec<f64> = b.next_obs[k][3 * JOINTS..4 * JOINTS]
                    .iter()
                    .map(|&x| psac::kernels::clearance::no_wire_to_inf(x) as f64)
                    .collect();
                let reward = b.reward[k] as f64;
                finite("reward", reward, F32)?;
                let no_wires = valid[k].1.wires.is_empty();
                for (j, &x) in d.iter().enumerate() {
                    distance(&format!("d[{j}]"), x, no_wires, F32)?;
                }
                Ok(json!({
                    "reward": reward,
                    "kind": b.kind[k].as_str(),
                    "terminated": b.terminated[k],
                    "d": d,
                }))
            })
            .collect();
        rows.into_iter()
    };
    for p in parsed {
        results.push(p.and_then(|_| out.next().expect("one result per valid line")));
    }
    Ok(())
}
