//! `psac pso` end to end: outputs, determinism from a seed, and the plan re-evaluated by
//! `psac model fitness` (the float64 model) giving the reported f.

mod common;

use common::psac;
use serde_json::Value;
use std::path::{Path, PathBuf};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("psac-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn plan(dir: &Path, device: &str, extra: &[&str]) -> Value {
    let mut args = vec!["pso", "--device", device, "--out", dir.to_str().unwrap()];
    args.extend_from_slice(extra);
    let out = psac(&args, "");
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for f in [
        "pso.json",
        "trajectory.csv",
        "joints.png",
        "motion.png",
        "motion.gif",
        "config.toml",
    ] {
        assert!(dir.join(f).is_file(), "{f} missing");
    }
    serde_json::from_str(&std::fs::read_to_string(dir.join("pso.json")).unwrap()).unwrap()
}

#[test]
fn pso_plans_the_paper_scenario_and_the_model_agrees() {
    for device in ["cpu", "gpu"] {
        let dir = tmp(device);
        let report = plan(&dir, device, &["--set", "run.seed=3"]);
        let p = &report["plans"][0];
        assert_eq!(p["f_ob"], 1, "{device}: {p}");
        assert!(p["min_clearance"].as_f64().unwrap() > 0.0);
        let f = p["f"].as_f64().unwrap();
        // FACTS.md: numpy / pyswarms reach f ≈ −0.2044 on this scenario.
        assert!(f < -0.20 && f > -0.2046, "{device}: f = {f}");
        // The float64 model re-evaluates the plan to the reported f.
        let line = format!("{{\"x\":{}}}\n", p["x"]);
        let out = psac(&["model", "fitness"], &line);
        let v: Value = serde_json::from_slice(&out.stdout).unwrap();
        assert!(
            (v["f"].as_f64().unwrap() - f).abs() <= 1e-12 * f.abs(),
            "{v} vs {f}"
        );
        // Between the K = 64 samples too: densely sampled, the plan stays collision-free.
        let out = psac(&["model", "fitness", "--set", "pso.samples=4001"], &line);
        let v: Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(v["f_ob"], 1, "{device}: dense samples collide: {v}");
        // The trajectory starts at q_s and ends at q_g.
        let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
        let rows: Vec<Vec<f64>> = csv
            .lines()
            .skip(1)
            .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
            .collect();
        assert_eq!(rows.len(), 401);
        assert!((rows[0][1] - 2.8369).abs() < 1e-12 && (rows[400][1] - 4.4077).abs() < 1e-9);
        assert!((rows[0][7] - 50.0).abs() < 0.01 && (rows[400][8] - 50.0).abs() < 0.01);
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn same_seed_same_plans() {
    for device in ["cpu", "gpu"] {
        let sets = [
            "--scenarios",
            "4",
            "--set",
            "scenario.distribution=random",
            "--set",
            "pso.iterations=30",
            "--set",
            "run.seed=11",
        ];
        let (a, b) = (tmp(&format!("{device}-a")), tmp(&format!("{device}-b")));
        let ra = plan(&a, device, &sets);
        let rb = plan(&b, device, &sets);
        assert_eq!(ra["plans"].as_array().unwrap().len(), 4);
        for k in 0..4 {
            assert_eq!(
                ra["plans"][k]["x"], rb["plans"][k]["x"],
                "{device} scenario {k}"
            );
        }
        assert!(ra["rejections"].as_u64().is_some());
        let _ = (std::fs::remove_dir_all(&a), std::fs::remove_dir_all(&b));
    }
}

#[test]
fn pso_rejects_bad_input_with_exit_2() {
    let out = psac(&["pso", "--device", "cpu", "--set", "pso.population=0"], "");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("pso.population = 0"));
    let out = psac(
        &[
            "pso",
            "--device",
            "cpu",
            "--set",
            "scenario.distribution=random",
            "--set",
            "scenario.random.wire_radius_min=500",
            "--set",
            "scenario.random.wire_radius_max=600",
            "--set",
            "scenario.random.max_rejections=20",
        ],
        "",
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("20 draws rejected"));
}
