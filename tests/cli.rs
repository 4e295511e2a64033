//! The `psac` binary: exit codes, messages and the JSON-lines interface.

mod common;

use common::{psac, text};

#[test]
fn check_default_config() {
    let out = psac(&["check"], "");
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let s = text(&out.stdout);
    assert!(
        s.contains("[scenario]") && s.contains("safety_margin = 2.0"),
        "{s}"
    );
    assert!(s.contains("per-link clearance at goal"));
    // The goal's link 4 row: 12.36 cm from the wire, margin 2.36 over the threshold 10.
    assert!(
        s.lines()
            .any(|l| l.trim_start().starts_with("4 ") && l.contains("12.36")),
        "{s}"
    );
}

#[test]
fn check_printed_radii_fails_with_exit_2() {
    let out = psac(
        &["check", "--config", "configs/paper-printed-radii.toml"],
        "",
    );
    assert_eq!(out.status.code(), Some(2));
    let e = text(&out.stderr);
    assert!(
        e.contains("link 4") && e.contains("12.36 < threshold 18"),
        "{e}"
    );
    assert!(text(&out.stdout).is_empty());
}

#[test]
fn set_overrides_and_errors() {
    let out = psac(&["check", "--set", "scenario.safety_margin=1.5"], "");
    assert_eq!(out.status.code(), Some(0));
    assert!(text(&out.stdout).contains("safety_margin = 1.5"));
    let out = psac(&["check", "--set", "scenario.bogus=1"], "");
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("scenario.bogus"));
    let out = psac(&["check", "--config", "configs/nope.toml"], "");
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("configs/nope.toml"));
}

#[test]
fn fk_prints_seven_points() {
    let out = psac(&["fk", "--q", "2.8369,2.1575,0.4422,0,0.5419,-0.3047"], "");
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let s = text(&out.stdout);
    let p6 = s
        .lines()
        .find(|l| l.trim_start().starts_with("p6"))
        .expect("p6 row");
    let v: Vec<f64> = p6
        .split_whitespace()
        .skip(1)
        .map(|x| x.parse().unwrap())
        .collect();
    assert!(
        (v[0] - 50.0).abs() < 0.01 && v[1].abs() < 0.01 && v[2].abs() < 0.01,
        "{p6}"
    );
    assert_eq!(
        s.lines()
            .filter(|l| l.trim_start().starts_with('p'))
            .count(),
        8
    ); // header + 7
    let bad = psac(&["fk", "--q", "1,2,3"], "");
    assert_eq!(bad.status.code(), Some(2));
    assert!(
        text(&bad.stderr)
            .contains("--q = 1,2,3: must be 6 joint angles (rad), comma-separated; 3 given"),
        "{}",
        text(&bad.stderr)
    );
}

#[test]
fn model_lines_in_order_with_errors_inline() {
    let input = "{\"q\":[0,0,0,0,0,0]}\nnot json\n{\"q\":[1,2]}\n\n{\"q\":[2.8369,2.1575,0.4422,0,0.5419,-0.3047]}\n";
    let out = psac(&["model", "fk"], input);
    assert_eq!(out.status.code(), Some(0));
    let lines: Vec<serde_json::Value> = text(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 5);
    let p3: Vec<f64> = lines[0]["points"][3]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert!(
        (p3[0] - 45.0).abs() < 1e-12 && (p3[1] + 15.0).abs() < 1e-12 && p3[2].abs() < 1e-12,
        "{p3:?}"
    );
    assert!(lines[1]["error"].is_string());
    assert!(lines[2]["error"].as_str().unwrap().contains("length"));
    assert!(lines[3]["error"].is_string());
    let p6 = &lines[4]["points"][6];
    assert!((p6[0].as_f64().unwrap() - 50.0).abs() < 0.01);
}

#[test]
fn model_segdist_sextic_fitness_reward() {
    let out = psac(
        &["model", "segdist"],
        "{\"p1\":[0,0,0],\"q1\":[10,0,0],\"p2\":[2,3,4],\"q2\":[12,3,4]}\n",
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["distance"].as_f64().unwrap(), 5.0);

    let line = "{\"theta0\":0.1,\"dtheta0\":0.2,\"ddtheta0\":0.3,\"thetaT\":1.0,\"dthetaT\":-0.5,\"ddthetaT\":0.4,\"a6\":0.01,\"T\":2.0,\"t\":[0.0,2.0]}\n";
    let v: serde_json::Value =
        serde_json::from_slice(&psac(&["model", "sextic"], line).stdout).unwrap();
    let th: Vec<f64> = v["theta"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let dth: Vec<f64> = v["dtheta"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let ddth: Vec<f64> = v["ddtheta"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert!((th[0] - 0.1).abs() < 1e-12 && (th[1] - 1.0).abs() < 1e-12);
    assert!((dth[0] - 0.2).abs() < 1e-12 && (dth[1] + 0.5).abs() < 1e-12);
    assert!((ddth[0] - 0.3).abs() < 1e-12 && (ddth[1] - 0.4).abs() < 1e-12);
    assert_eq!(v["coeffs"].as_array().unwrap().len(), 7);

    let out = psac(
        &["model", "fitness"],
        "{\"x\":[0,0,0,0,0,0,3]}\n{\"x\":[0,0,0,0,0,0,3],\"wires\":[]}\n{\"x\":[0,0,0,0,0,0,0]}\n",
    );
    let rows: Vec<serde_json::Value> = text(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(rows[0]["f_ob"], 0);
    assert_eq!(rows[0]["f"].as_f64().unwrap(), 0.0);
    assert_eq!(rows[1]["f_ob"], 1);
    assert!(rows[1]["f"].as_f64().unwrap() < 0.0);
    assert!(rows[1]["min_clearance"].is_null());
    assert!(rows[2]["error"].as_str().unwrap().contains("T"));

    let out = psac(&["model", "reward"], "{\"q_l\":[4.4,2.1575,0.4422,0,0.5419,1.2661],\"q\":[4.4077,2.1575,0.4422,0,0.5419,1.2661]}\n");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["kind"], "success");
    assert_eq!(v["terminated"], true);
    assert_eq!(v["reward"].as_f64().unwrap(), 200.0);
    assert_eq!(v["d"].as_array().unwrap().len(), 6);
}
