//! `psac model <op> --device cpu`: each line on the float64 model, streamed.

use super::check::{coordinates, distance, duration, finite, finite_all, fitness_value, F64};
use super::input::{
    line_fitness_params, line_wires, parse_line, FitnessIn, FitnessOut, FkIn, RewardIn, SegdistIn,
    SexticIn,
};
use super::{lines, Op};
use psac::config::Config;
use psac::model::{self, Sextic};
use serde_json::{json, Value};
use std::io::{BufRead, Write};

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
            for (name, p) in [("p1", i.p1), ("q1", i.q1), ("p2", i.p2), ("q2", i.q2)] {
                coordinates(name, &p)?;
            }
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
        // Each result as soon as it is known: a stream that then fails loses none.
        output.flush()?;
    }
    output.flush()
}
