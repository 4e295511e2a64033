//! `psac model <op>`: a JSON-lines scripting and cross-checking interface to the model.
//!
//! One JSON object per input line, one JSON object per output line, in order. A line that does
//! not parse or fails a check gets `{"error": "..."}` and the rest go on: a line that is not
//! UTF-8, a value out of range, a result that overflows (a non-finite number anywhere but an
//! infinite distance with no wires, which is written as `null`). All numbers are plain JSON
//! floats (shortest round-trip form).

use crate::config::Config;
use crate::model::{self, Sextic, Wire, JOINTS};
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use std::io::{BufRead, Write};

/// The lines of `input`, one item per line (ended by `\n` or `\r\n`; the last one may be
/// unterminated), read as bytes: a line that is not UTF-8 is an `Err` with the reason and the
/// lines after it are read as usual. Only I/O errors end it.
pub struct Lines<R> {
    input: R,
    buf: Vec<u8>,
}

/// The lines of `input` (see [`Lines`]).
pub fn lines<R: BufRead>(input: R) -> Lines<R> {
    Lines {
        input,
        buf: Vec::new(),
    }
}

impl<R: BufRead> Iterator for Lines<R> {
    type Item = std::io::Result<Result<String, String>>;

    fn next(&mut self) -> Option<Self::Item> {
        self.buf.clear();
        match self.input.read_until(b'\n', &mut self.buf) {
            Err(e) => Some(Err(e)),
            Ok(0) => None,
            Ok(_) => {
                if self.buf.last() == Some(&b'\n') {
                    self.buf.pop();
                    if self.buf.last() == Some(&b'\r') {
                        self.buf.pop();
                    }
                }
                let bytes = std::mem::take(&mut self.buf);
                Some(Ok(String::from_utf8(bytes).map_err(|e| {
                    format!("malformed input: the line is not UTF-8 ({e})")
                })))
            }
        }
    }
}

/// `x` as written in messages: plain, or in exponent form when that is long.
fn num(x: f64) -> String {
    if x != 0.0 && x.is_finite() && !(1e-6..1e16).contains(&x.abs()) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

/// A line's text, or why it has none.
fn text(line: &Result<String, String>) -> Result<&str, String> {
    line.as_deref().map_err(Clone::clone)
}

/// Fails when the result `field` is not a finite number: the computation overflowed
/// (`precision`: float64 on the CPU, float32 in the kernels).
fn finite(field: &str, x: f64, precision: &str) -> Result<(), String> {
    if x.is_finite() {
        Ok(())
    } else {
        Err(format!(
            "numeric overflow: {field} = {x} is not a finite number in {precision} (the line's \
             values are too large)"
        ))
    }
}

/// [`finite`] for every element `field[i]`.
fn finite_all(field: &str, xs: &[f64], precision: &str) -> Result<(), String> {
    for (i, &x) in xs.iter().enumerate() {
        finite(&format!("{field}[{i}]"), x, precision)?;
    }
    Ok(())
}

/// A distance result: +∞ means "no wire" when there is none; anything else must be finite.
fn distance(field: &str, x: f64, no_wires: bool, precision: &str) -> Result<(), String> {
    if no_wires && x == f64::INFINITY {
        Ok(())
    } else {
        finite(field, x, precision)
    }
}

const F32: &str = "float32 (the kernels' precision; use --device cpu for float64)";
const F64: &str = "float64";

/// Fails when input `field` has a value beyond float32's range (it would become ±∞ on the way
/// to a kernel).
fn fits_f32(field: &str, xs: &[f64]) -> Result<(), String> {
    for (i, &x) in xs.iter().enumerate() {
        if (x as f32).is_infinite() {
            return Err(format!(
                "{field}[{i}] = {}: beyond float32's range (±{:e}), which the kernels compute \
                 in; use --device cpu",
                num(x),
                f32::MAX
            ));
        }
    }
    Ok(())
}

/// A line's wires as flat values, for [`fits_f32`].
fn wire_values(wires: &Option<Vec<WireIn>>) -> Vec<f64> {
    wires
        .iter()
        .flatten()
        .flat_map(|w| w.iter().flatten().copied())
        .collect()
}

/// The duration `field = t` of a sextic: > 0, and neither so large that T⁶ overflows nor so
/// small that T⁵ underflows to 0 (the coefficients divide by T³, T⁴, T⁵), in float64 or, for a
/// kernel, float32.
fn duration(field: &str, t: f64, kernel: bool) -> Result<(), String> {
    if t <= 0.0 || !t.is_finite() {
        return Err(format!("{field} = {}: must be > 0", num(t)));
    }
    let (p6, p5, max, min, precision) = if kernel {
        let t = t as f32;
        let (max, min) = (
            f32::MAX.powf(1.0 / 6.0),
            (f32::MIN_POSITIVE * f32::EPSILON).powf(0.2),
        );
        (
            t.powi(6) as f64,
            t.powi(5) as f64,
            max as f64,
            min as f64,
            "float32",
        )
    } else {
        let (max, min) = (
            f64::MAX.powf(1.0 / 6.0),
            (f64::MIN_POSITIVE * f64::EPSILON).powf(0.2),
        );
        (t.powi(6), t.powi(5), max, min, "float64")
    };
    if !p6.is_finite() {
        return Err(format!(
            "{field} = {}: too large: the sextic needs T⁶, which overflows {precision} (T at \
             most about {max:.1e})",
            num(t)
        ));
    }
    if p5 == 0.0 {
        return Err(format!(
            "{field} = {}: too small: T⁵ underflows to 0 in {precision} and the sextic divides \
             by it (T at least about {min:.1e})",
            num(t)
        ));
    }
    Ok(())
}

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
    duration("x[6] = T", input.x[JOINTS], false)?;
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

/// The `fitness` output line of result `out` of parameters `p`, or why there is none: a part
/// that overflowed (named), or a zero cost (f = −1/0), with its real cause.
fn fitness_value(
    out: FitnessOut,
    p: &model::FitnessParams,
    precision: &str,
) -> Result<Value, String> {
    finite_all("dtheta", &out.dtheta, precision)?;
    finite("sum_dtheta", out.sum_dtheta, precision)?;
    finite("dL", out.d_l, precision)?;
    distance(
        "min_clearance",
        out.min_clearance,
        p.wires.is_empty(),
        precision,
    )?;
    if !out.f.is_finite() {
        // Its parts are finite: the cost η1·ΣΔθ + η2·ΔL is zero.
        let cost = p.eta_joint * out.sum_dtheta + p.eta_path * out.d_l;
        return Err(if p.start == p.goal {
            format!("the trajectory does not move (eta1·ΣΔθ + eta2·ΔL = {cost}): q_s equals q_g")
        } else {
            format!(
                "the trajectory's cost eta1·ΣΔθ + eta2·ΔL = {} · {} + {} · {} = {cost} is zero, \
                 so f = −1/cost is undefined",
                p.eta_joint, out.sum_dtheta, p.eta_path, out.d_l
            )
        });
    }
    Ok(serde_json::to_value(out).expect("plain data"))
}

/// Evaluates one line on the CPU float64 model.
pub fn eval_line(op: Op, config: &Config, line: &str) -> Result<Value, String> {
    match op {
        Op::Fk => {
            let input: FkIn = parse_line(line)?;
            let points = config.robot_model().joint_points(&input.q);
            let points: Vec<[f64; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
            for (k, p) in points.iter().enumerate() {
                finite_all(&format!("points[{k}]"), p, F64)?;
            }
            Ok(json!({ "points": points }))
        }
        Op::Segdist => {
            let i: SegdistIn = parse_line(line)?;
            let d = model::segment_distance(
                model::v3::<f64>(i.p1),
                model::v3(i.q1),
                model::v3(i.p2),
                model::v3(i.q2),
            );
            finite("distance", d, F64)?;
            Ok(json!({ "distance": d }))
        }
        Op::Sextic => {
            let i: SexticIn = parse_line(line)?;
            duration("T", i.T, false)?;
            let bc = model::Boundary {
                theta0: i.theta0,
                dtheta0: i.dtheta0,
                ddtheta0: i.ddtheta0,
                theta_t: i.thetaT,
                dtheta_t: i.dthetaT,
                ddtheta_t: i.ddthetaT,
            };
            let s = Sextic::new(&bc, i.a6, i.T);
            let theta: Vec<f64> = i.t.iter().map(|&t| s.theta(t)).collect();
            let dtheta: Vec<f64> = i.t.iter().map(|&t| s.dtheta(t)).collect();
            let ddtheta: Vec<f64> = i.t.iter().map(|&t| s.ddtheta(t)).collect();
            finite_all("coeffs", &s.coeffs, F64)?;
            finite_all("theta", &theta, F64)?;
            finite_all("dtheta", &dtheta, F64)?;
            finite_all("ddtheta", &ddtheta, F64)?;
            Ok(json!({
                "coeffs": s.coeffs,
                "theta": theta,
                "dtheta": dtheta,
                "ddtheta": ddtheta,
            }))
        }
        Op::Fitness => {
            let input: FitnessIn = parse_line(line)?;
            let p = line_fitness_params(config, &input)?;
            let r = model::evaluate_fitness(&p, &input.x);
            fitness_value(FitnessOut::from(r), &p, F64)
        }
        Op::Reward => {
            let input: RewardIn = parse_line(line)?;
            let wires = line_wires(config, &input.wires)?;
            let goal = input.q_g.unwrap_or_else(|| config.goal());
            let out =
                model::step_reward(&config.reward_params(), &input.q_l, &input.q, &goal, &wires);
            finite("reward", out.reward, F64)?;
            for (j, &d) in out.distance.iter().enumerate() {
                distance(&format!("d[{j}]"), d, wires.is_empty(), F64)?;
            }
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
    for line in lines(input) {
        let value = line?
            .and_then(|line| eval_line(op, config, &line))
            .unwrap_or_else(|e| json!({ "error": e }));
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
    // A line that is not UTF-8 keeps its place as an error, like one that does not parse.
    let lines: Vec<Result<String, String>> = lines(input).collect::<Result<_, _>>()?;
    let mut results: Vec<Result<Value, String>> = Vec::with_capacity(lines.len());
    let count = |n: usize| {
        u32::try_from(n).map_err(|_| {
            std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                format!("{n} lines: at most {} fit one kernel launch", u32::MAX),
            )
        })
    };
    match op {
        Op::Fk => {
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
        }
        Op::Segdist => {
            let parsed: Vec<Result<SegdistIn, String>> = lines
                .iter()
                .map(|l| {
                    let i: SegdistIn = parse_line(text(l)?)?;
                    for (name, p) in [("p1", i.p1), ("q1", i.q1), ("p2", i.p2), ("q2", i.q2)] {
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
        }
        Op::Fitness => {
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
                let scenarios: Vec<model::FitnessParams> =
                    valid.iter().map(|(_, p)| p.clone()).collect();
                let set = ScenarioSet::new(&scenarios).map_err(std::io::Error::other)?;
                let x: Vec<[f32; JOINTS + 1]> =
                    valid.iter().map(|(i, _)| i.x.map(|v| v as f32)).collect();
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
        }
        Op::Reward => {
            // Through the env kernel: one instance per line, started at q_l, stepped with the
            // action q − q_l at α_s = 1 (no clipping, no time limit, no distance cap).
            use crate::env::{EnvSetup, VecEnv};
            use crate::scenario::Scenario;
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
                    max_steps: u32::MAX,
                    distance_cap: f32::MAX as f64,
                    scenarios: valid.iter().map(|(_, s)| s.clone()).collect(),
                    scenario_of: (0..count(valid.len())?).collect(),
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
                let rows: Vec<Result<Value, String>> = (0..valid.len())
                    .map(|k| {
                        let d: Vec<f64> = b.next_obs[k][3 * JOINTS..4 * JOINTS]
                            .iter()
                            .map(|&x| crate::kernels::clearance::no_wire_to_inf(x) as f64)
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
