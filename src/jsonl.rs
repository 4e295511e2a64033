//! `psac model <op>`: a JSON-lines scripting and cross-checking interface to the model.
//!
//! One JSON object per input line, one JSON object per output line, in order. A line that does
//! not parse or fails a check gets `{"error": "..."}` and the rest go on. All numbers are plain
//! JSON floats (shortest round-trip form); an infinite distance (no wires) is written as `null`.

use crate::config::Config;
use crate::model::{self, Sextic, Wire, JOINTS};
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use std::io::{BufRead, Write};

/// The operations `psac model` offers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Op {
    /// `{"q":[6]}` → `{"points":[[x,y,z] ×7]}`.
    Fk,
    /// `{"p1","q1","p2","q2"}` → `{"distance":d}`.
    Segdist,
    /// Boundary conditions, `a6`, `T`, `t:[...]` → coefficients and θ, θ̇, θ̈ at each t.
    Sextic,
    /// `{"x":[7]}` (optional `q_s`, `q_g`, `wires`) → eq. 10 and its parts.
    Fitness,
    /// `{"q_l":[6],"q":[6]}` (optional `q_g`, `wires`) → reward, kind, terminated, d.
    Reward,
}

impl Op {
    /// The op's name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Op::Fk => "fk",
            Op::Segdist => "segdist",
            Op::Sextic => "sextic",
            Op::Fitness => "fitness",
            Op::Reward => "reward",
        }
    }

    /// Whether `--device gpu` evaluates this op with a kernel.
    pub fn has_kernel(self) -> bool {
        matches!(self, Op::Fk | Op::Segdist | Op::Fitness | Op::Reward)
    }
}

/// A wire on an input line: two end points; its radius is the config's `scenario.wire_radius`.
type WireIn = [[f64; 3]; 2];

/// `fk` input.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FkIn {
    /// Joint configuration (rad).
    pub q: [f64; JOINTS],
}

/// `segdist` input.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SegdistIn {
    /// First segment start.
    pub p1: [f64; 3],
    /// First segment end.
    pub q1: [f64; 3],
    /// Second segment start.
    pub p2: [f64; 3],
    /// Second segment end.
    pub q2: [f64; 3],
}

/// `sextic` input.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)]
struct SexticIn {
    theta0: f64,
    dtheta0: f64,
    ddtheta0: f64,
    thetaT: f64,
    dthetaT: f64,
    ddthetaT: f64,
    a6: f64,
    T: f64,
    t: Vec<f64>,
}

/// `fitness` input.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FitnessIn {
    /// `(a_6^1..a_6^6, T)`.
    pub x: [f64; JOINTS + 1],
    /// Overrides the config's start.
    pub q_s: Option<[f64; JOINTS]>,
    /// Overrides the config's goal.
    pub q_g: Option<[f64; JOINTS]>,
    /// Overrides the config's wires.
    pub wires: Option<Vec<WireIn>>,
}

/// `reward` input.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RewardIn {
    /// Previous configuration.
    pub q_l: [f64; JOINTS],
    /// Current configuration.
    pub q: [f64; JOINTS],
    /// Overrides the config's goal.
    pub q_g: Option<[f64; JOINTS]>,
    /// Overrides the config's wires.
    pub wires: Option<Vec<WireIn>>,
}

/// `fitness` output.
#[derive(Debug, Serialize)]
pub struct FitnessOut {
    /// 0 or 1.
    pub f_ob: u32,
    /// Δθ per joint.
    pub dtheta: [f64; JOINTS],
    /// Σ Δθ.
    pub sum_dtheta: f64,
    /// ΔL.
    #[serde(rename = "dL")]
    pub d_l: f64,
    /// eq. 10.
    pub f: f64,
    /// Minimum of distance − threshold; `null` with no wires.
    pub min_clearance: f64,
}

impl From<model::FitnessResult<f64>> for FitnessOut {
    fn from(r: model::FitnessResult<f64>) -> Self {
        FitnessOut {
            f_ob: r.f_ob,
            dtheta: r.dtheta,
            sum_dtheta: r.sum_dtheta,
            d_l: r.path_length,
            f: r.f,
            min_clearance: r.min_clearance,
        }
    }
}

/// Parses one input line as `T`, with a message that says what was expected.
pub fn parse_line<T: for<'de> Deserialize<'de>>(line: &str) -> Result<T, String> {
    if line.trim().is_empty() {
        return Err("empty line: expected one JSON object".into());
    }
    serde_json::from_str(line).map_err(|e| format!("malformed input: {e}"))
}

/// Resolves a line's wire override against the config (radius from `scenario.wire_radius`).
pub fn line_wires(config: &Config, wires: &Option<Vec<WireIn>>) -> Result<Vec<Wire>, String> {
    match wires {
        None => Ok(config.wires()),
        Some(ws) => Ok(ws
            .iter()
            .map(|[from, to]| Wire {
                from: *from,
                to: *to,
                radius: config.scenario.wire_radius,
            })
            .collect()),
    }
}

/// Fitness parameters for one line: the config's, with the line's overrides.
pub fn line_fitness_params(
    config: &Config,
    input: &FitnessIn,
) -> Result<model::FitnessParams, String> {
    if input.x[JOINTS] <= 0.0 || !input.x[JOINTS].is_finite() {
        return Err(format!("x[6] = T = {}: must be > 0", input.x[JOINTS]));
    }
    let mut p = config.fitness_params();
    if let Some(q) = input.q_s {
        p.start = q;
    }
    if let Some(q) = input.q_g {
        p.goal = q;
    }
    p.wires = line_wires(config, &input.wires)?;
    Ok(p)
}

/// Evaluates one line on the CPU float64 model.
pub fn eval_line(op: Op, config: &Config, line: &str) -> Result<Value, String> {
    match op {
        Op::Fk => {
            let input: FkIn = parse_line(line)?;
            let points = config.robot_model().joint_points(&input.q);
            Ok(json!({ "points": points.iter().map(|p| [p.x, p.y, p.z]).collect::<Vec<_>>() }))
        }
        Op::Segdist => {
            let i: SegdistIn = parse_line(line)?;
            let d = model::segment_distance(
                model::v3::<f64>(i.p1),
                model::v3(i.q1),
                model::v3(i.p2),
                model::v3(i.q2),
            );
            Ok(json!({ "distance": d }))
        }
        Op::Sextic => {
            let i: SexticIn = parse_line(line)?;
            if i.T <= 0.0 || !i.T.is_finite() {
                return Err(format!("T = {}: must be > 0", i.T));
            }
            let bc = model::Boundary {
                theta0: i.theta0,
                dtheta0: i.dtheta0,
                ddtheta0: i.ddtheta0,
                theta_t: i.thetaT,
                dtheta_t: i.dthetaT,
                ddtheta_t: i.ddthetaT,
            };
            let s = Sextic::new(&bc, i.a6, i.T);
            Ok(json!({
                "coeffs": s.coeffs,
                "theta": i.t.iter().map(|&t| s.theta(t)).collect::<Vec<_>>(),
                "dtheta": i.t.iter().map(|&t| s.dtheta(t)).collect::<Vec<_>>(),
                "ddtheta": i.t.iter().map(|&t| s.ddtheta(t)).collect::<Vec<_>>(),
            }))
        }
        Op::Fitness => {
            let input: FitnessIn = parse_line(line)?;
            let p = line_fitness_params(config, &input)?;
            let r = model::evaluate_fitness(&p, &input.x);
            if !r.f.is_finite() {
                return Err(format!(
                    "the trajectory does not move (eta1·ΣΔθ + eta2·ΔL = {}): q_s equals q_g",
                    p.eta_joint * r.sum_dtheta + p.eta_path * r.path_length
                ));
            }
            Ok(serde_json::to_value(FitnessOut::from(r)).expect("plain data"))
        }
        Op::Reward => {
            let input: RewardIn = parse_line(line)?;
            let wires = line_wires(config, &input.wires)?;
            let goal = input.q_g.unwrap_or_else(|| config.goal());
            let out =
                model::step_reward(&config.reward_params(), &input.q_l, &input.q, &goal, &wires);
            Ok(json!({
                "reward": out.reward,
                "kind": out.kind.as_str(),
                "terminated": out.terminated,
                "d": out.distance,
            }))
        }
    }
}

/// Streams `input` to `output`, one result line per input line.
pub fn run(
    op: Op,
    config: &Config,
    input: impl BufRead,
    mut output: impl Write,
) -> std::io::Result<()> {
    for line in input.lines() {
        let line = line?;
        let value = eval_line(op, config, &line).unwrap_or_else(|e| json!({ "error": e }));
        writeln!(output, "{value}")?;
    }
    output.flush()
}

/// Reads every line, evaluates the valid ones in one batched kernel launch on `ctx`, and writes
/// one result line per input line, in order (`psac model <op> --device gpu`).
pub fn run_gpu(
    op: Op,
    config: &Config,
    ctx: &crate::gpu::GpuContext,
    input: impl BufRead,
    mut output: impl Write,
) -> std::io::Result<()> {
    use crate::kernels::{
        sextic_fitness::ScenarioSet, FkKernel, SegdistKernel, SexticFitnessKernel,
    };
    let lines: Vec<String> = input.lines().collect::<Result<_, _>>()?;
    let mut results: Vec<Result<Value, String>> = Vec::with_capacity(lines.len());
    match op {
        Op::Fk => {
            let parsed: Vec<Result<FkIn, String>> = lines.iter().map(|l| parse_line(l)).collect();
            let q: Vec<[f32; JOINTS]> = parsed
                .iter()
                .flatten()
                .map(|i| i.q.map(|x| x as f32))
                .collect();
            let mut out = FkKernel::new(ctx)
                .run(ctx, &config.robot_model(), &q)
                .into_iter();
            for p in parsed {
                results.push(p.map(|_| {
                    let pts = out.next().expect("one result per valid line");
                    json!({ "points": pts.iter().map(|p| p.map(f64::from)).collect::<Vec<_>>() })
                }));
            }
        }
        Op::Segdist => {
            let parsed: Vec<Result<SegdistIn, String>> =
                lines.iter().map(|l| parse_line(l)).collect();
            let pairs: Vec<[[f32; 3]; 4]> = parsed
                .iter()
                .flatten()
                .map(|i| [i.p1, i.q1, i.p2, i.q2].map(|p| p.map(|x| x as f32)))
                .collect();
            let mut out = SegdistKernel::new(ctx).run(ctx, &pairs).into_iter();
            for p in parsed {
                results.push(p.map(|_| json!({ "distance": out.next().expect("one result per valid line") as f64 })));
            }
        }
        Op::Fitness => {
            let parsed: Vec<Result<(FitnessIn, model::FitnessParams), String>> = lines
                .iter()
                .map(|l| {
                    let i: FitnessIn = parse_line(l)?;
                    let p = line_fitness_params(config, &i)?;
                    Ok((i, p))
                })
                .collect();
            let valid: Vec<&(FitnessIn, model::FitnessParams)> = parsed.iter().flatten().collect();
            let mut out = if valid.is_empty() {
                Vec::new().into_iter()
            } else {
                // One scenario per line (its own start, goal and wires), one dispatch for all.
                let scenarios: Vec<model::FitnessParams> =
                    valid.iter().map(|(_, p)| p.clone()).collect();
                let set = ScenarioSet::new(&scenarios).map_err(std::io::Error::other)?;
                let x: Vec<[f32; JOINTS + 1]> =
                    valid.iter().map(|(i, _)| i.x.map(|v| v as f32)).collect();
                let idx: Vec<u32> = (0..x.len() as u32).collect();
                SexticFitnessKernel::new(ctx)
                    .run(ctx, &set, &x, &idx)
                    .map_err(std::io::Error::other)?
                    .into_iter()
            };
            for p in parsed {
                results.push(p.and_then(|_| {
                    let r = out.next().expect("one result per valid line").result();
                    if !r.f.is_finite() {
                        return Err(
                            "the trajectory does not move (eta1·ΣΔθ + eta2·ΔL = 0): q_s equals q_g"
                                .into(),
                        );
                    }
                    Ok(serde_json::to_value(FitnessOut {
                        f_ob: r.f_ob,
                        dtheta: r.dtheta.map(f64::from),
                        sum_dtheta: r.sum_dtheta as f64,
                        d_l: r.path_length as f64,
                        f: r.f as f64,
                        min_clearance: r.min_clearance as f64,
                    })
                    .expect("plain data"))
                }));
            }
        }
        Op::Reward => {
            // Through the env kernel: one instance per line, started at q_l, stepped with the
            // action q − q_l at α_s = 1 (no clipping, no time limit, no distance cap).
            use crate::env::{EnvSetup, VecEnv};
            use crate::scenario::Scenario;
            let parsed: Vec<Result<(RewardIn, Scenario), String>> = lines
                .iter()
                .map(|l| {
                    let i: RewardIn = parse_line(l)?;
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
                    max_steps: u32::MAX,
                    distance_cap: f32::MAX as f64,
                    scenarios: valid.iter().map(|(_, s)| s.clone()).collect(),
                    scenario_of: (0..valid.len() as u32).collect(),
                    rejections: 0,
                    start_noise: 0.0,
                    noise_seed: 0,
                };
                let actions: Vec<[f32; JOINTS]> = valid
                    .iter()
                    .map(|(i, _)| std::array::from_fn(|j| (i.q[j] - i.q_l[j]) as f32))
                    .collect();
                let mut env =
                    crate::kernels::env::GpuEnv::new(ctx, setup).map_err(std::io::Error::other)?;
                let b = env.step(&actions);
                let rows: Vec<Value> = (0..valid.len())
                    .map(|k| {
                        let d: Vec<f64> = b.next_obs[k][3 * JOINTS..4 * JOINTS]
                            .iter()
                            .map(|&x| crate::kernels::clearance::no_wire_to_inf(x) as f64)
                            .collect();
                        json!({
                            "reward": b.reward[k] as f64,
                            "kind": b.kind[k].as_str(),
                            "terminated": b.terminated[k],
                            "d": d,
                        })
                    })
                    .collect();
                rows.into_iter()
            };
            for p in parsed {
                results.push(p.map(|_| out.next().expect("one result per valid line")));
            }
        }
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
