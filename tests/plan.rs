//! The certified planner: `psac plan` and `psac plan --serve` end to end, and the library's
//! planner on held-out scenarios with the committed generalisation policy (every returned
//! plan certified and clear under an independent dense check; hybrid never below PSO).

mod common;

use common::{psac, run_bytes, text};
use psac::config::{Config, PlanMethod};
use psac::plan::certify::dense_collides;
use psac::plan::{actor::HostActor, Planner};
use psac::problem::Problem;
use serde_json::Value;
use std::path::Path;

const POLICY: &str = "docs/results/generalise-shield/psac.safetensors";
const CONFIG: &str = "configs/generalise-shield.toml";

fn check_plan(v: &Value, start: &[f64], goal: &[f64]) {
    assert_eq!(v["planned"], true, "{v}");
    assert_eq!(v["certificate"]["certified"], true, "{v}");
    let w = v["waypoints"].as_array().unwrap();
    let t = v["times"].as_array().unwrap();
    assert_eq!(w.len(), t.len());
    let q = |k: usize| -> Vec<f64> {
        w[k].as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    assert_eq!(q(0), start);
    assert_eq!(q(w.len() - 1), goal, "ends exactly at the goal");
    for k in 1..w.len() {
        let step = (0..6)
            .map(|j| (q(k)[j] - q(k - 1)[j]).abs())
            .fold(0.0, f64::max);
        assert!(step <= 0.05 + 1e-9, "waypoint {k}: joint step {step}");
        assert!(t[k].as_f64().unwrap() > t[k - 1].as_f64().unwrap());
    }
    // A certified lower bound above 0 (null: +∞, no wires to come near).
    let lb = &v["certificate"]["lower_bound"];
    assert!(lb.is_null() || lb.as_f64().unwrap() > 0.0, "{lb}");
}

#[test]
fn plan_prints_a_certified_timed_path_of_the_paper_scenario() {
    let out = psac(&["plan", "--method", "pso"], "");
    assert!(out.status.success(), "{}", text(&out.stderr));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let c = Config::load(None, &[]).unwrap();
    check_plan(&v, &c.start(), &c.goal());
    assert_eq!(v["source"], "pso");
    // The paper plan's smallest clearance is its tight goal (2.36 cm beyond the threshold).
    let m = v["certificate"]["min_clearance"].as_f64().unwrap();
    assert!(m > 0.0 && m < 2.5, "{m}");
}

#[test]
fn plan_names_bad_scenarios_and_missing_policies_with_exit_2() {
    let dir = std::env::temp_dir().join(format!("psac-plan-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let wires = dir.join("wires.json");
    std::fs::write(&wires, r#"[{"from": [0, 0, 1e300], "to": [1, 1, 1]}]"#).unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["plan"], "--policy"),
        (
            vec!["plan", "--method", "pso", "--start", "1,2,3"],
            "--start",
        ),
        (
            vec!["plan", "--method", "pso", "--goal", "9,0,0,0,0,0"],
            "goal[0]",
        ),
        (
            vec![
                "plan",
                "--method",
                "pso",
                "--wires",
                wires.to_str().unwrap(),
            ],
            "wires[0].from[2]",
        ),
        (
            vec!["plan", "--method", "pso", "--set", "planner.joint_step=0"],
            "planner.joint_step",
        ),
    ];
    for (args, field) in cases {
        let out = psac(&args, "");
        assert_eq!(
            out.status.code(),
            Some(2),
            "{args:?}: {}",
            text(&out.stderr)
        );
        assert!(
            text(&out.stderr).contains(field),
            "{args:?}: {}",
            text(&out.stderr)
        );
    }
}

#[test]
fn serve_answers_every_line_and_survives_bad_ones() {
    let c = Config::load(Some(Path::new(CONFIG)), &[]).unwrap();
    let good = serde_json::json!({
        "start": c.start(), "goal": c.goal(),
        "wires": [{"from": [60.0, -60.0, 20.0], "to": [60.0, 60.0, 20.0], "radius": 0.5}],
    })
    .to_string();
    let pso =
        serde_json::json!({"method": "pso", "start": c.start(), "goal": c.goal(), "wires": []})
            .to_string();
    let mut input = Vec::new();
    for line in [
        good.as_bytes(),
        b"{not json",
        b"\xff\xfe not utf-8",
        &vec![b'x'; 3 << 20],
        br#"{"start": [0, 0, 0, 0, 0, 99]}"#,
        br#"{"goal": [1, 2, 3]}"#,
        br#"{"speed": 1}"#,
        b"",
        pso.as_bytes(),
    ] {
        input.extend_from_slice(line);
        input.push(b'\n');
    }
    // The last line has no newline.
    input.extend_from_slice(good.as_bytes());
    let out = run_bytes(
        env!("CARGO_BIN_EXE_psac"),
        &["plan", "--serve", "--policy", POLICY, "-c", CONFIG],
        &input,
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    let lines: Vec<Value> = text(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 10, "one answer per line");
    for k in [0, 8, 9] {
        check_plan(&lines[k], &c.start(), &c.goal());
    }
    assert_eq!(lines[0]["method"], "hybrid");
    assert_eq!(lines[8]["method"], "pso");
    let err = |k: usize| lines[k]["error"].as_str().unwrap_or_default().to_string();
    assert!(err(1).contains("malformed"), "{}", err(1));
    assert!(err(2).contains("UTF-8"), "{}", err(2));
    assert!(err(3).contains("longer than"), "{}", err(3));
    assert!(err(4).contains("start[5]"), "{}", err(4));
    assert!(err(5).contains("malformed"), "{}", err(5));
    assert!(err(6).contains("speed"), "{}", err(6));
    assert!(err(7).contains("malformed"), "{}", err(7));
}

/// 24 held-out scenarios of the shield study's distribution (4–5 wires: out of it, where the
/// policy alone fails most): every plan any method returns is certified and passes the dense
/// check, and hybrid succeeds at least as often as PSO alone.
#[test]
fn every_returned_plan_is_clear_and_hybrid_is_never_below_pso() {
    let sets = [
        "scenario.count=24",
        "scenario.random.seed=4242",
        "scenario.random.wires_min=4",
        "scenario.random.wires_max=5",
        "scenario.random.spread=0.8",
    ]
    .map(String::from);
    let base = Config::load(Some(Path::new(CONFIG)), &sets).unwrap();
    let (config, sac) = psac::train::policy::load_for(Path::new(POLICY), &base).unwrap();
    let planner = Planner::new(&config, Some(HostActor::of(&sac))).unwrap();
    let problem = Problem::resolve(&config).unwrap();
    let mut planned = std::collections::HashMap::new();
    for method in [PlanMethod::Policy, PlanMethod::Pso, PlanMethod::Hybrid] {
        let mut ok = 0;
        for s in &problem.scenarios {
            match planner.plan(s, method).unwrap() {
                Ok(p) => {
                    ok += 1;
                    assert!(p.certificate.certified);
                    assert_eq!(p.waypoints[0], s.start);
                    assert_eq!(*p.waypoints.last().unwrap(), s.goal);
                    assert!(
                        !dense_collides(planner.run(), s, &p.waypoints),
                        "{method:?}"
                    );
                }
                Err(u) => assert_eq!(u.reason, "no certified path found"),
            }
        }
        planned.insert(method, ok);
    }
    let (policy, pso, hybrid) = (
        planned[&PlanMethod::Policy],
        planned[&PlanMethod::Pso],
        planned[&PlanMethod::Hybrid],
    );
    assert!(hybrid >= pso && hybrid >= policy, "{planned:?}");
    assert!(pso >= 18, "{planned:?}");
}

#[test]
fn plan_reads_a_scenario_file_and_the_flags_alike() {
    let dir = std::env::temp_dir().join(format!("psac-plan-files-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let start = [2.9, 2.1, 0.5, 0.1, 0.5, -0.2];
    let goal = [4.3, 2.2, 0.4, 0.0, 0.6, 1.2];
    let wire = serde_json::json!([{"from": [-40.0, 40.0, -50.0], "to": [-40.0, 40.0, 50.0], "radius": 0.5}]);
    let scenario = dir.join("scenario.json");
    std::fs::write(
        &scenario,
        serde_json::json!({"start": start, "goal": goal, "wires": wire}).to_string(),
    )
    .unwrap();
    let wires = dir.join("wires.json");
    std::fs::write(&wires, wire.to_string()).unwrap();
    let q = |v: &[f64]| {
        v.iter()
            .map(|x| x.to_string())
            .collect::<Vec<_>>()
            .join(",")
    };
    let (qs, qg) = (q(&start), q(&goal));
    let from_file = psac(
        &[
            "plan",
            "--method",
            "pso",
            "--scenario",
            scenario.to_str().unwrap(),
        ],
        "",
    );
    let from_flags = psac(
        &[
            "plan",
            "--method",
            "pso",
            "--start",
            &qs,
            "--goal",
            &qg,
            "--wires",
            wires.to_str().unwrap(),
        ],
        "",
    );
    let mut plans = Vec::new();
    for out in [from_file, from_flags] {
        assert!(out.status.success(), "{}", text(&out.stderr));
        let v: Value = serde_json::from_slice(&out.stdout).unwrap();
        check_plan(&v, &start, &goal);
        plans.push(v["waypoints"].clone());
    }
    assert_eq!(plans[0], plans[1], "the same scenario, the same plan");
}

#[test]
fn eval_planner_judges_methods_side_by_side() {
    let dir = std::env::temp_dir().join(format!("psac-plan-eval-{}", std::process::id()));
    let out = psac(
        &[
            "eval",
            "--policy",
            POLICY,
            "-c",
            CONFIG,
            "--scenarios",
            "12",
            "--scenario-seed",
            "77",
            "--planner",
            "hybrid,pso",
            "--out",
            dir.to_str().unwrap(),
            "--json",
        ],
        "",
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["scenarios"], 12);
    let methods = v["methods"].as_array().unwrap();
    assert_eq!(methods.len(), 2);
    for (m, name) in methods.iter().zip(["hybrid", "pso"]) {
        assert_eq!(m["method"], name);
        assert_eq!(m["certified_collisions"], 0);
        let l = &m["latency_ms"];
        assert!(l["p50"].as_f64().unwrap() > 0.0);
        assert!(l["p50"].as_f64() <= l["p95"].as_f64() && l["p95"].as_f64() <= l["max"].as_f64());
        assert!(m["success"]["count"].as_u64().unwrap() >= 9, "{m}");
    }
    assert!(dir.join("planner.json").is_file() && dir.join("planner.md").is_file());
    // --planner needs a held-out draw.
    let bad = psac(
        &["eval", "--policy", POLICY, "-c", CONFIG, "--planner", "pso"],
        "",
    );
    assert_eq!(bad.status.code(), Some(2), "{}", text(&bad.stderr));
}

#[test]
fn eval_of_a_policy_file_writes_fresh_numbered_directories_under_runs() {
    let cwd = std::env::temp_dir().join(format!("psac-eval-cwd-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&cwd);
    std::fs::create_dir_all(&cwd).unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let (policy, config) = (root.join(POLICY), root.join(CONFIG));
    for n in 1..=2 {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_psac"))
            .args([
                "eval",
                "--policy",
                policy.to_str().unwrap(),
                "-c",
                config.to_str().unwrap(),
            ])
            .args(["--episodes", "1"])
            .current_dir(&cwd)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", text(&out.stderr));
        let dir = cwd.join(format!("runs/eval-{n}"));
        assert!(dir.join("eval.json").is_file(), "{}", text(&out.stdout));
        assert!(text(&out.stdout).contains(&format!("runs/eval-{n}")));
    }
    assert!(
        !cwd.join("eval").exists(),
        "nothing beside the policy's working directory"
    );
    let _ = std::fs::remove_dir_all(&cwd);
}
