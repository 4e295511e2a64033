//! `psac eval --planner hybrid,policy,pso --scenarios N --scenario-seed S [--peer]`: the
//! certified planner judged like its peers on N held-out scenarios, one plan per scenario
//! and method, planned one at a time (the latency a caller sees): success, returned plans
//! that collide (by an independent check: every segment sampled at 101 points, which must
//! find none), latency p50 / p95 / max, path length, jerk and duration, per method side by
//! side; with `--peer`, OMPL's RRT-Connect (`benches/peers/plan_ompl.py`) on the same
//! scenarios in the same invocation, its paths certified by psac's check.

use super::heldout::Rate;
use psac::config::PlanMethod;
use psac::model::JOINTS;
use psac::plan::certify::dense_collides;
use psac::plan::Planner;
use psac::problem::scenario::Scenario;
use serde::Serialize;
use serde_json::Value;
use std::path::Path;

/// Latency figures (ms).
#[derive(Debug, Clone, Serialize)]
pub struct Latency {
    /// Median.
    pub p50: f64,
    /// 95th percentile (nearest rank).
    pub p95: f64,
    /// Largest.
    pub max: f64,
    /// Mean.
    pub mean: f64,
}

impl Latency {
    /// Of `seconds` (one per scenario; none gives zeros).
    pub fn of(seconds: &[f64]) -> Latency {
        let mut ms: Vec<f64> = seconds.iter().map(|s| 1e3 * s).collect();
        ms.sort_by(f64::total_cmp);
        let rank = |p: f64| {
            if ms.is_empty() {
                0.0
            } else {
                ms[((p * ms.len() as f64).ceil() as usize).clamp(1, ms.len()) - 1]
            }
        };
        Latency {
            p50: rank(0.5),
            p95: rank(0.95),
            max: ms.last().copied().unwrap_or(0.0),
            mean: if ms.is_empty() {
                0.0
            } else {
                ms.iter().sum::<f64>() / ms.len() as f64
            },
        }
    }
}

/// One method's figures.
#[derive(Debug, Clone, Serialize)]
pub struct MethodStats {
    /// hybrid, policy, pso or the peer's name.
    pub method: String,
    /// Scenarios planned.
    pub scenarios: usize,
    /// Plans returned (certified), with the 95% Wilson interval.
    pub success: Rate,
    /// Returned plans that the independent dense check finds colliding (must be 0).
    pub certified_collisions: usize,
    /// Per-scenario latency (every scenario, planned or not).
    pub latency_ms: Latency,
    /// Mean joint-space path length of the returned plans (rad).
    pub mean_path_length: f64,
    /// Mean jerk of the returned plans (rad² per step³, at `planner.joint_step`).
    pub mean_jerk: f64,
    /// Mean duration of the returned plans under the velocity and acceleration limits (s).
    pub mean_duration_s: f64,
    /// Returned plans by the stage that produced them (`policy`, `pso`, `pso_seeded`).
    pub sources: std::collections::BTreeMap<String, usize>,
    /// The peer only: paths it reported found, before psac's certificate.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub peer_reported: Option<usize>,
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        0.0
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

/// Plans every scenario with `method`, one at a time, after one untimed warm-up plan.
pub fn judge(
    planner: &Planner,
    scenarios: &[Scenario],
    method: PlanMethod,
    mut progress: impl FnMut(usize),
) -> Result<MethodStats, psac::error::InputError> {
    let _ = planner.plan(&scenarios[0], method)?;
    let (mut seconds, mut lengths, mut jerks, mut durations) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut ok, mut collisions) = (0, 0);
    let mut sources = std::collections::BTreeMap::new();
    for (k, s) in scenarios.iter().enumerate() {
        let r = planner.plan(s, method)?;
        match r {
            Ok(p) => {
                seconds.push(p.latency_s);
                ok += 1;
                if dense_collides(planner.run(), s, &p.waypoints) {
                    collisions += 1;
                }
                lengths.push(p.path_length);
                jerks.push(p.jerk);
                durations.push(p.duration);
                *sources.entry(p.source.to_string()).or_insert(0) += 1;
            }
            Err(u) => seconds.push(u.latency_s),
        }
        progress(k + 1);
    }
    Ok(MethodStats {
        method: method.name().into(),
        scenarios: scenarios.len(),
        success: Rate::wilson(ok, scenarios.len()),
        certified_collisions: collisions,
        latency_ms: Latency::of(&seconds),
        mean_path_length: mean(&lengths),
        mean_jerk: mean(&jerks),
        mean_duration_s: mean(&durations),
        sources,
        peer_reported: None,
    })
}

/// The OMPL peer on `scenarios` (time limit `time_limit` s per scenario; its script and
/// problem file written into `work`), its paths certified by `planner`'s check: its figures,
/// or why there are none.
pub fn judge_peer(
    planner: &Planner,
    scenarios: &[Scenario],
    time_limit: f64,
    work: &Path,
) -> Result<MethodStats, String> {
    let config = planner.config();
    let r = &config.robot;
    let problem = serde_json::json!({
        "robot": {
            "dh": r.dh,
            "link_radius": r.link_radius,
            "q_min": r.q_min,
            "q_max": r.q_max,
        },
        "safety_margin": config.scenario.safety_margin + config.planner.clearance,
        "time_limit_s": time_limit,
        "simplify": true,
        "resolution": 0.005,
        "seed": config.run.seed,
        "scenarios": scenarios.iter().map(|s| serde_json::json!({
            "start": s.start,
            "goal": s.goal,
            "wires": s.wires,
        })).collect::<Vec<_>>(),
    });
    std::fs::create_dir_all(work).map_err(|e| format!("{}: {e}", work.display()))?;
    let file = work.join("problem.json");
    std::fs::write(&file, problem.to_string()).map_err(|e| format!("{}: {e}", file.display()))?;
    let script = work.join("plan_ompl.py");
    std::fs::write(&script, include_str!("../../benches/peers/plan_ompl.py"))
        .map_err(|e| format!("{}: {e}", script.display()))?;
    let python = super::bench::peers::python();
    let out = std::process::Command::new(&python)
        .arg(&script)
        .arg("--problem")
        .arg(&file)
        .stderr(std::process::Stdio::inherit())
        .output()
        .map_err(|e| format!("could not start {python}: {e}"))?;
    if !out.status.success() {
        return Err(format!(
            "the OMPL peer failed ({}; `pip install ompl` installs it)",
            out.status
        ));
    }
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stdout.lines().last().unwrap_or("");
    let v: Value =
        serde_json::from_str(line).map_err(|e| format!("the peer printed {line:?}: {e}"))?;
    let results = v["results"]
        .as_array()
        .ok_or("the peer's JSON has no results")?;
    if results.len() != scenarios.len() {
        return Err(format!(
            "the peer answered {} of {} scenarios",
            results.len(),
            scenarios.len()
        ));
    }
    let (mut seconds, mut lengths, mut jerks) = (Vec::new(), Vec::new(), Vec::new());
    let (mut reported, mut ok, mut collisions) = (0, 0, 0);
    for (res, s) in results.iter().zip(scenarios) {
        if let Some(x) = res["latency_s"].as_f64() {
            seconds.push(x);
        }
        if res["success"].as_bool() != Some(true) {
            continue;
        }
        reported += 1;
        let path: Vec<[f64; JOINTS]> = res["waypoints"]
            .as_array()
            .map(|ws| {
                ws.iter()
                    .filter_map(|w| serde_json::from_value::<[f64; JOINTS]>(w.clone()).ok())
                    .collect()
            })
            .unwrap_or_default();
        // Judged on psac's terms: the motion between its waypoints, at the same step.
        let waypoints = psac::plan::timing::resample(&path, config.planner.joint_step);
        if planner.certify(s, &waypoints).certified {
            ok += 1;
            let (len, jerk) = psac::train::eval::path_metrics(&waypoints);
            lengths.push(len);
            jerks.push(jerk);
        } else if dense_collides(planner.run(), s, &waypoints) {
            collisions += 1;
        }
    }
    Ok(MethodStats {
        method: v["peer"].as_str().unwrap_or("ompl").to_string(),
        scenarios: scenarios.len(),
        success: Rate::wilson(ok, scenarios.len()),
        certified_collisions: collisions,
        latency_ms: Latency::of(&seconds),
        mean_path_length: mean(&lengths),
        mean_jerk: mean(&jerks),
        mean_duration_s: 0.0,
        sources: Default::default(),
        peer_reported: Some(reported),
    })
}

/// The methods' figures as a markdown table.
pub fn markdown(stats: &[MethodStats]) -> String {
    let mut t = String::from(
        "| method | success | collisions of returned paths | latency p50 (ms) | p95 (ms) | max (ms) | path length (rad) | jerk | duration (s) | paths from |\n|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for s in stats {
        let from = match s.peer_reported {
            Some(n) => format!("{n} reported found, {} certified", s.success.count),
            None => s
                .sources
                .iter()
                .map(|(k, v)| format!("{k} {v}"))
                .collect::<Vec<_>>()
                .join(", "),
        };
        let duration = if s.peer_reported.is_some() {
            "-".to_string()
        } else {
            format!("{:.2}", s.mean_duration_s)
        };
        t += &format!(
            "| {} | {} ({}/{}) | {} | {:.2} | {:.2} | {:.2} | {:.3} | {:.2e} | {} | {} |\n",
            s.method,
            s.success,
            s.success.count,
            s.scenarios,
            s.certified_collisions,
            s.latency_ms.p50,
            s.latency_ms.p95,
            s.latency_ms.max,
            s.mean_path_length,
            s.mean_jerk,
            duration,
            from
        );
    }
    t
}

/// The report of `psac eval --planner`.
#[derive(Debug, Clone, Serialize)]
pub struct PlannerReport {
    /// scenario.random.seed of the held-out draw.
    pub scenario_seed: u64,
    /// Scenarios drawn.
    pub scenarios: usize,
    /// Draws rejected on the way.
    pub rejections: usize,
    /// Threads the planner ran on.
    pub threads: usize,
    /// The peer's time limit per scenario (s), with --peer.
    pub peer_time_limit_s: Option<f64>,
    /// One entry per method (and the peer).
    pub methods: Vec<MethodStats>,
    /// Why the peer has no figures, if it was asked for and has none.
    pub peer_error: Option<String>,
}

/// `psac eval --planner ...`: judges the planner with `sac`'s actor on `problem`'s held-out
/// scenarios, writes `planner.json` and `planner.md` into `out` and prints the table.
pub fn run(
    run: &psac::run::Run,
    sac: &psac::sac::Sac,
    heldout: &super::heldout::HeldoutFlags,
    out: &Path,
    json: bool,
) -> Result<(), super::error::Error> {
    use super::error::Error;
    if heldout.peer && !(heldout.peer_time_limit > 0.0 && heldout.peer_time_limit <= 3600.0) {
        return Err(psac::error::InputError::new(
            "--peer-time-limit",
            heldout.peer_time_limit,
            "a time in (0, 3600] s",
        )
        .into());
    }
    let planner = Planner::new(&run.config, Some(psac::plan::actor::HostActor::of(sac)))?;
    let scenarios = &run.problem.scenarios;
    let mut methods = Vec::new();
    for &m in &heldout.planner {
        let t0 = std::time::Instant::now();
        let n = scenarios.len();
        let stats = judge(&planner, scenarios, m, |k| {
            if k % 64 == 0 || k == n {
                eprintln!(
                    "planner {}: {k}/{n} scenarios [{:.1} s]",
                    m.name(),
                    t0.elapsed().as_secs_f64()
                );
            }
        })?;
        methods.push(stats);
    }
    let mut peer_error = None;
    if heldout.peer {
        eprintln!("peer: OMPL RRT-Connect on {} scenarios", scenarios.len());
        let work = std::env::temp_dir().join(format!("psac-ompl-{}", std::process::id()));
        let peer = judge_peer(&planner, scenarios, heldout.peer_time_limit, &work);
        let _ = std::fs::remove_dir_all(&work);
        match peer {
            Ok(s) => methods.push(s),
            Err(e) => {
                eprintln!("peer: {e}");
                peer_error = Some(e);
            }
        }
    }
    let report = PlannerReport {
        scenario_seed: heldout
            .scenario_seed
            .unwrap_or(run.config.scenario.random.seed),
        scenarios: scenarios.len(),
        rejections: run.problem.rejections,
        threads: rayon::current_num_threads(),
        peer_time_limit_s: heldout.peer.then_some(heldout.peer_time_limit),
        methods,
        peer_error,
    };
    std::fs::create_dir_all(out).map_err(|e| Error::failed(format!("{}: {e}", out.display())))?;
    let text = serde_json::to_string_pretty(&report).expect("plain data");
    let write = |name: &str, body: String| {
        let p = out.join(name);
        psac::files::write_atomic(&p, body.as_bytes())
            .map_err(|e| Error::failed(format!("{}: {e}", p.display())))
    };
    write("planner.json", text.clone() + "\n")?;
    let table = markdown(&report.methods);
    write("planner.md", table.clone())?;
    if json {
        println!("{text}");
    } else {
        println!(
            "{} held-out scenarios (scenario seed {}), one plan at a time on {} threads:\n{table}wrote {}",
            report.scenarios,
            report.scenario_seed,
            report.threads,
            out.join("planner.json").display()
        );
    }
    Ok(())
}
