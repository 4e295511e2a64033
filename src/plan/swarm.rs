//! `psac pso`: plan sextic trajectories with the particle swarm for the run's scenarios, and
//! write the plans (`pso.json`), the first plan sampled finely (`trajectory.csv`) and its
//! figures (`joints.png`, `motion.png`) beside the resolved config.

use crate::error::InputError;
use crate::gpu::device::Backend;
use crate::model::DIMS;
use crate::model::{evaluate_fitness, FitnessParams, Sextic, JOINTS};
use crate::problem::scenario::Scenario;
use crate::problem::Problem;
use crate::pso::{optimise, Progress, PsoRun, SwarmProblem};
use crate::run::Run;
use serde::Serialize;
use std::io::Write;
use std::path::Path;

/// One scenario's plan, as written to `pso.json`.
#[derive(Debug, Clone, Serialize)]
pub struct PlanRecord {
    /// Scenario index.
    pub scenario: usize,
    /// q_s.
    pub start: [f64; JOINTS],
    /// q_g.
    pub goal: [f64; JOINTS],
    /// Wires as `[[from], [to], radius]`.
    pub wires: Vec<([f64; 3], [f64; 3], f64)>,
    /// The best decision vector `(a6_1..a6_6, T)`.
    pub x: [f64; DIMS],
    /// f of `x` in the float64 model (what `psac model fitness` gives).
    pub f: f64,
    /// f as the swarm saw it (float32, with the clearance guard).
    pub f_optimiser: f64,
    /// 1 collision-free, 0 collision (float64 model).
    pub f_ob: u32,
    /// Δθ per joint.
    pub dtheta: [f64; JOINTS],
    /// Σ Δθ.
    pub sum_dtheta: f64,
    /// ΔL.
    #[serde(rename = "dL")]
    pub d_l: f64,
    /// Minimum clearance (null without wires).
    pub min_clearance: f64,
    /// Iterations run.
    pub iterations: usize,
    /// Wall time of the run that planned it (s; all swarms step together).
    pub wall_s: f64,
    /// Where it ran.
    pub adapter: String,
}

/// The whole of `pso.json`.
#[derive(Debug, Clone, Serialize)]
pub struct PsoReport {
    /// Where the swarms ran.
    pub adapter: String,
    /// run.seed.
    pub seed: u64,
    /// Scenarios (= swarms).
    pub scenarios: usize,
    /// Rejected scenario draws.
    pub rejections: usize,
    /// Particles per swarm.
    pub population: usize,
    /// Iterations run.
    pub iterations: usize,
    /// Fitness evaluations over all swarms.
    pub evaluations: u64,
    /// Wall time (s).
    pub wall_s: f64,
    /// evaluations / wall_s.
    pub evaluations_per_s: f64,
    /// Scenarios whose plan is collision-free in the float64 model.
    pub collision_free: usize,
    /// One record per scenario.
    pub plans: Vec<PlanRecord>,
}

/// Plans every scenario of `problem` with its `swarms` (one per scenario: `Run::swarms`, or
/// P-SAC's `Run::plan_swarms`) on `backend`, reporting progress through `on_progress`.
pub fn plan(
    problem: &Problem,
    swarms: SwarmProblem,
    backend: &Backend,
    on_progress: impl FnMut(&Progress),
) -> Result<PsoReport, InputError> {
    let SwarmProblem {
        params,
        swarm_params,
        spec,
    } = swarms;
    let mut swarms = crate::pso::open(&spec, swarm_params, backend)?;
    let adapter = swarms.backend();
    let run: PsoRun = optimise(&mut *swarms, &spec, on_progress);
    let plans: Vec<PlanRecord> = run
        .bests
        .iter()
        .zip(&problem.scenarios)
        .zip(&params)
        .enumerate()
        .map(|(k, ((best, sc), p))| record(k, sc, p, best.x, best.f, &run, &adapter))
        .collect();
    Ok(PsoReport {
        adapter,
        seed: spec.seed,
        scenarios: plans.len(),
        rejections: problem.rejections,
        population: spec.population,
        iterations: run.iterations,
        evaluations: run.evaluations,
        wall_s: run.wall_s,
        evaluations_per_s: run.evaluations as f64 / run.wall_s,
        collision_free: plans.iter().filter(|p| p.f_ob == 1).count(),
        plans,
    })
}

fn record(
    k: usize,
    sc: &Scenario,
    p: &FitnessParams,
    x32: [f32; DIMS],
    f32_best: f32,
    run: &PsoRun,
    adapter: &str,
) -> PlanRecord {
    let x = x32.map(f64::from);
    let r = evaluate_fitness(p, &x);
    PlanRecord {
        scenario: k,
        start: sc.start,
        goal: sc.goal,
        wires: sc.wires.iter().map(|w| (w.from, w.to, w.radius)).collect(),
        x,
        f: r.f,
        f_optimiser: f32_best as f64,
        f_ob: r.f_ob,
        dtheta: r.dtheta,
        sum_dtheta: r.sum_dtheta,
        d_l: r.path_length,
        min_clearance: r.min_clearance,
        iterations: run.iterations,
        wall_s: run.wall_s,
        adapter: adapter.to_string(),
    }
}

/// A plan sampled in time: times, joint angles, joint origins.
pub type SampledPlan = (Vec<f64>, Vec<[f64; JOINTS]>, Vec<[[f64; 3]; JOINTS + 1]>);

/// `samples` points of the plan `x` for `p`: times, joint angles and joint origins.
pub fn sample_plan(p: &FitnessParams, x: &[f64; DIMS], samples: usize) -> SampledPlan {
    let (t, q) = sample_plan_joints(p, x, samples);
    let pts = q
        .iter()
        .map(|q| p.robot.joint_points(q).map(|v| [v.x, v.y, v.z]))
        .collect();
    (t, q, pts)
}

/// Times and joint angles of `samples` points of the plan (no kinematics).
pub(crate) fn sample_plan_joints(
    p: &FitnessParams,
    x: &[f64; DIMS],
    samples: usize,
) -> (Vec<f64>, Vec<[f64; JOINTS]>) {
    let bcs = p.boundaries();
    let sextics: [Sextic<f64>; JOINTS] =
        std::array::from_fn(|i| Sextic::new(&bcs[i], x[i], x[JOINTS]));
    let t: Vec<f64> = (0..samples)
        .map(|k| sextics[0].sample_time(k, samples))
        .collect();
    let q = t
        .iter()
        .map(|&t| std::array::from_fn(|i| sextics[i].theta(t)))
        .collect();
    (t, q)
}

/// Writes `pso.json`, `trajectory.csv` (plan of scenario 0), `joints.png`, `motion.png` and
/// `config.toml` (the resolved config) into `dir`.
pub fn write_outputs(dir: &Path, run: &Run, report: &PsoReport) -> Result<(), String> {
    let (config, problem) = (&run.config, &run.problem);
    let io = |e: std::io::Error| format!("cannot write to {}: {e}", dir.display());
    std::fs::create_dir_all(dir).map_err(io)?;
    let text = crate::files::provenance::Provenance::here(&report.adapter).toml_comment()
        + &config.to_toml();
    crate::files::write_atomic(&dir.join("config.toml"), text.as_bytes()).map_err(io)?;
    // Streamed to the file: a report of 500 000 scenarios is about a gigabyte of JSON.
    crate::files::write_with(&dir.join("pso.json"), |w| {
        serde_json::to_writer_pretty(&mut *w, report)?;
        w.write_all(b"\n")
    })
    .map_err(io)?;
    let first = &report.plans[0];
    let sc = Scenario {
        start: first.start,
        goal: first.goal,
        wires: first
            .wires
            .iter()
            .map(|&(from, to, radius)| crate::model::Wire { from, to, radius })
            .collect(),
    };
    let p = problem.fitness_for(&sc);
    let (t, q, pts) = sample_plan(&p, &first.x, 401);
    crate::files::write_with(&dir.join("trajectory.csv"), |csv| {
        writeln!(csv, "t,q1,q2,q3,q4,q5,q6,x,y,z")?;
        for k in 0..t.len() {
            let [x, y, z] = pts[k][JOINTS];
            let qs: Vec<String> = q[k].iter().map(|v| v.to_string()).collect();
            writeln!(csv, "{},{},{x},{y},{z}", t[k], qs.join(","))?;
        }
        Ok(())
    })
    .map_err(io)?;
    let title = format!(
        "PSO plan, scenario 0: f = {:.4}, min clearance {:.3} cm",
        first.f, first.min_clearance
    );
    crate::plot::joints_png(&dir.join("joints.png"), &title, &t, &q)?;
    crate::plot::motion_figures(
        dir,
        "PSO plan, scenario 0",
        &crate::plot::Motion {
            arm: &pts,
            times: &t,
            time_desc: "t (s)",
            wires: &sc.wires,
            link_radius: p.link_radius,
        },
    )
}

/// SPEC §7 step 2: the plan `x` resampled into joint waypoints, from q_s to exactly q_g, whose
/// increment between consecutive waypoints never exceeds `step` on any joint. Walks a fine
/// time grid and keeps the last grid point still within `step` of the previous waypoint.
pub fn waypoints(p: &FitnessParams, x: &[f64; DIMS], step: f64) -> Vec<[f64; JOINTS]> {
    const FINE: usize = 20_000;
    let (_, q) = sample_plan_joints(p, x, FINE + 1);
    walk(&q, &p.goal, step)
}

/// Waypoints along the fine grid `q` (from q_s, its first point; grid steps far below `step`)
/// to exactly `goal`, never more than `step` apart on any joint: keeps the last grid point
/// still within `step` of the previous waypoint.
pub(crate) fn walk(q: &[[f64; JOINTS]], goal: &[f64; JOINTS], step: f64) -> Vec<[f64; JOINTS]> {
    let within =
        |a: &[f64; JOINTS], b: &[f64; JOINTS]| (0..JOINTS).all(|j| (a[j] - b[j]).abs() <= step);
    let fine = q.len() - 1;
    let mut out = vec![q[0]];
    for k in 1..=fine {
        let last = *out.last().expect("starts with q_s");
        if !within(&last, &q[k]) {
            // q[k-1] is within `step` of `last` (grid steps are far below `step`).
            out.push(q[k - 1]);
        }
    }
    let last = *out.last().expect("non-empty");
    if last != *goal {
        if !within(&last, goal) {
            out.push(q[fine - 1]);
        }
        out.push(*goal);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    #[test]
    fn waypoints_step_at_most_alpha_and_end_at_the_goal() {
        let c = Config::load(None, &[]).unwrap();
        let p = c.fitness_params();
        let x = [
            -0.0010819802803581375,
            0.0025683486275778107,
            0.00029729899825799676,
            -0.0012895699649747,
            0.0015327505540876241,
            0.0019225619202706164,
            5.0,
        ];
        for step in [0.05, 0.01, 0.2] {
            let w = waypoints(&p, &x, step);
            assert_eq!(w[0], p.start);
            assert_eq!(*w.last().unwrap(), p.goal);
            for (k, pair) in w.windows(2).enumerate() {
                for (j, (a, b)) in pair[0].iter().zip(&pair[1]).enumerate() {
                    let inc = (b - a).abs();
                    assert!(inc <= step + 1e-12, "step {k} joint {j}: {inc}");
                }
            }
            // Nearly every step uses most of the budget on some joint (no wasted steps).
            let full = (1..w.len() - 1)
                .filter(|&k| (0..JOINTS).any(|j| (w[k][j] - w[k - 1][j]).abs() > 0.95 * step))
                .count();
            assert!(full + 2 >= w.len() - 1, "{full} of {}", w.len());
        }
    }
}
