//! `psac model` against an independent float64 implementation (tests/reference/psac_ref.py,
//! written from SPEC.md without reading the Rust sources: 4×4 DH products, Ericsson's
//! segment routine, Gaussian elimination for the sextic). Fresh random inputs every run plus
//! the hard cases; every number must agree to 1e-9 relative (1e-9 absolute near zero).
//! The seed is printed; set PSAC_TEST_SEED to replay one.

mod common;

use common::{json_lines, psac, run, seed};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{json, Value};
use std::f64::consts::FRAC_PI_2;

fn both(op: &str, lines: &[Value]) -> (Vec<Value>, Vec<Value>) {
    let input: String = lines.iter().map(|l| format!("{l}\n")).collect();
    let ours = json_lines(
        &psac(&["model", op, "--config", "configs/paper.toml"], &input),
        "psac model",
    );
    let reference = [
        "tests/reference/psac_ref.py",
        op,
        "--config",
        "configs/paper.toml",
    ];
    let theirs = json_lines(&run("python3", &reference, &input), "the python3 reference");
    assert_eq!(ours.len(), lines.len());
    assert_eq!(theirs.len(), lines.len());
    (ours, theirs)
}

/// Walks two JSON values; numbers must agree to `rel` relative or `abs` absolute.
fn compare(path: &str, a: &Value, b: &Value, rel: f64, abs: f64) -> Result<(), String> {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            let ok = (x - y).abs() <= abs.max(rel * x.abs().max(y.abs()));
            if ok {
                Ok(())
            } else {
                Err(format!("{path}: {x} vs {y}"))
            }
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => x
            .iter()
            .zip(y)
            .enumerate()
            .try_for_each(|(i, (p, q))| compare(&format!("{path}[{i}]"), p, q, rel, abs)),
        (Value::Object(x), Value::Object(y)) => {
            let mut kx: Vec<_> = x.keys().collect();
            let mut ky: Vec<_> = y.keys().collect();
            kx.sort();
            ky.sort();
            if kx != ky {
                return Err(format!("{path}: keys {kx:?} vs {ky:?}"));
            }
            x.iter()
                .try_for_each(|(k, v)| compare(&format!("{path}.{k}"), v, &y[k], rel, abs))
        }
        _ if a == b => Ok(()),
        _ => Err(format!("{path}: {a} vs {b}")),
    }
}

fn check_all(op: &str, lines: &[Value], ours: &[Value], theirs: &[Value]) {
    let mut failures = Vec::new();
    for (i, (a, b)) in ours.iter().zip(theirs).enumerate() {
        assert!(
            a.get("error").is_none(),
            "{op} line {i} {}: psac error {a}",
            lines[i]
        );
        assert!(
            b.get("error").is_none(),
            "{op} line {i} {}: reference error {b}",
            lines[i]
        );
        if let Err(e) = compare("", a, b, 1e-9, 1e-9) {
            failures.push(format!("line {i} {}: {e}", lines[i]));
        }
    }
    assert!(
        failures.is_empty(),
        "{op}: {} mismatches:\n{}",
        failures.len(),
        failures[..failures.len().min(10)].join("\n")
    );
}

fn q_rand(rng: &mut impl Rng, lim: f64) -> Vec<f64> {
    (0..6).map(|_| rng.random_range(-lim..lim)).collect()
}

fn p_rand(rng: &mut impl Rng) -> Vec<f64> {
    (0..3).map(|_| rng.random_range(-80.0..80.0)).collect()
}

#[test]
fn fk_matches_reference() {
    let mut rng = ChaCha8Rng::seed_from_u64(seed());
    let mut lines: Vec<Value> = (0..500)
        .map(|_| json!({ "q": q_rand(&mut rng, std::f64::consts::TAU) }))
        .collect();
    // Singular and special poses: zero, the paper's, wrist aligned, huge angles.
    lines.push(json!({ "q": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0] }));
    lines.push(json!({ "q": [2.8369, 2.1575, 0.4422, 0.0, 0.5419, -0.3047] }));
    lines.push(json!({ "q": [0.0, FRAC_PI_2, -FRAC_PI_2, 0.0, 0.0, 0.0] }));
    lines.push(json!({ "q": [100.0, -50.0, 31.4, 0.0, 1e-12, -1e-12] }));
    let (a, b) = both("fk", &lines);
    // FK coordinates are O(100) cm: 1e-9 relative to the arm's reach.
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        compare("", x, y, 1e-9, 1e-9 * 100.0)
            .unwrap_or_else(|e| panic!("fk line {i} {}: {e}", lines[i]));
    }
}

#[test]
fn segdist_matches_reference() {
    let mut rng = ChaCha8Rng::seed_from_u64(seed());
    let mut lines = Vec::new();
    for k in 0..1500 {
        let (p1, q1, p2, mut q2) = (
            p_rand(&mut rng),
            p_rand(&mut rng),
            p_rand(&mut rng),
            p_rand(&mut rng),
        );
        match k % 6 {
            // Parallel (and anti-parallel): q2 − p2 ∥ q1 − p1.
            1 => {
                let s = rng.random_range(-2.0..2.0);
                q2 = (0..3).map(|c| p2[c] + s * (q1[c] - p1[c])).collect();
            }
            // Collinear: p2, q2 on the line through p1, q1.
            2 => {
                let (s, t) = (rng.random_range(-1.5..2.5), rng.random_range(-1.5..2.5));
                let p2: Vec<f64> = (0..3).map(|c| p1[c] + s * (q1[c] - p1[c])).collect();
                let q2: Vec<f64> = (0..3).map(|c| p1[c] + t * (q1[c] - p1[c])).collect();
                lines.push(json!({ "p1": p1, "q1": q1, "p2": p2, "q2": q2 }));
                continue;
            }
            // Zero-length second segment (a point), and both points.
            3 => q2 = p2.clone(),
            4 => {
                lines.push(json!({ "p1": p1, "q1": p1, "p2": p2, "q2": p2 }));
                continue;
            }
            // Crossing: both pass through one point m.
            5 => {
                let m = p_rand(&mut rng);
                let q1: Vec<f64> = (0..3).map(|c| 2.0 * m[c] - p1[c]).collect();
                let q2: Vec<f64> = (0..3).map(|c| 2.0 * m[c] - p2[c]).collect();
                lines.push(json!({ "p1": p1, "q1": q1, "p2": p2, "q2": q2 }));
                continue;
            }
            _ => {}
        }
        lines.push(json!({ "p1": p1, "q1": q1, "p2": p2, "q2": q2 }));
    }
    let (a, b) = both("segdist", &lines);
    // Collinear and crossing pairs have true distance 0: rounding leaves ~1e-14 cm, so the
    // absolute floor is 1e-9 cm.
    check_all("segdist", &lines, &a, &b);
}

#[test]
fn sextic_matches_reference() {
    let mut rng = ChaCha8Rng::seed_from_u64(seed());
    let lines: Vec<Value> = (0..400)
        .map(|k| {
            let zero = k % 2 == 0;
            let d = |rng: &mut ChaCha8Rng| if zero { 0.0 } else { rng.random_range(-2.0..2.0) };
            let tt: f64 = rng.random_range(0.5..6.0);
            let ts: Vec<f64> = (0..9).map(|j| tt * j as f64 / 8.0).collect();
            json!({
                "theta0": rng.random_range(-6.0..6.0), "dtheta0": d(&mut rng), "ddtheta0": d(&mut rng),
                "thetaT": rng.random_range(-6.0..6.0), "dthetaT": d(&mut rng), "ddthetaT": d(&mut rng),
                "a6": rng.random_range(-0.05..0.05), "T": tt, "t": ts,
            })
        })
        .collect();
    let (a, b) = both("sextic", &lines);
    // θ, θ̇, θ̈ are O(1–100) with coefficients up to ~10³: 1e-9 relative, 1e-9 absolute.
    check_all("sextic", &lines, &a, &b);
}

fn free_x(rng: &mut impl Rng) -> Vec<f64> {
    let mut x: Vec<f64> = (0..6).map(|_| rng.random_range(-0.0128..0.0128)).collect();
    x.push(rng.random_range(2.0..5.0));
    x
}

#[test]
fn fitness_matches_reference() {
    let mut rng = ChaCha8Rng::seed_from_u64(seed());
    let mut lines = Vec::new();
    for k in 0..240 {
        let x = free_x(&mut rng);
        lines.push(match k % 4 {
            0 | 1 => json!({ "x": x }),
            2 => json!({ "x": x, "wires": [] }),
            _ => json!({
                "x": x,
                "q_s": q_rand(&mut rng, 3.0),
                "q_g": q_rand(&mut rng, 3.0),
                "wires": [[p_rand(&mut rng), p_rand(&mut rng)], [p_rand(&mut rng), p_rand(&mut rng)]],
            }),
        });
    }
    lines.push(json!({ "x": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 3.0] }));
    let (a, b) = both("fitness", &lines);
    let mut agree = 0;
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        // f_ob may only differ where the clearance is within rounding of the threshold.
        let c = x["min_clearance"].as_f64().unwrap_or(f64::INFINITY);
        if x["f_ob"] != y["f_ob"] {
            assert!(
                c.abs() < 1e-9,
                "line {i}: f_ob {} vs {} at clearance {c}",
                x["f_ob"],
                y["f_ob"]
            );
            continue;
        }
        compare("", x, y, 1e-9, 1e-9)
            .unwrap_or_else(|e| panic!("fitness line {i} {}: {e}", lines[i]));
        agree += 1;
    }
    assert!(agree >= lines.len() - 1);
    let free = a.iter().filter(|v| v["f_ob"] == 1).count();
    let hit = a.iter().filter(|v| v["f_ob"] == 0).count();
    assert!(
        free > 20 && hit > 20,
        "both outcomes must be exercised: {free} free, {hit} colliding"
    );
}

#[test]
fn reward_matches_reference() {
    let mut rng = ChaCha8Rng::seed_from_u64(seed());
    let goal = [4.4077, 2.1575, 0.4422, 0.0, 0.5419, 1.2661];
    let mut lines = Vec::new();
    for k in 0..800 {
        let q_l = q_rand(&mut rng, 6.0);
        let line = match k % 5 {
            // Near the goal: success and the saturated guidance.
            0 => {
                // Every other one within ε = 0.05 for sure (‖·‖ ≤ √6·0.015 < 0.037).
                let r = if k % 10 == 0 { 0.015 } else { 0.06 };
                let q: Vec<f64> = goal.iter().map(|g| g + rng.random_range(-r..r)).collect();
                let q_l: Vec<f64> = q
                    .iter()
                    .map(|x| x + rng.random_range(-0.05..0.05))
                    .collect();
                json!({ "q_l": q_l, "q": q })
            }
            // Out of range on one joint.
            1 => {
                let mut q = q_rand(&mut rng, 6.0);
                q[k % 6] = if k % 2 == 0 { 6.5 } else { -6.3 };
                json!({ "q_l": q_l, "q": q })
            }
            // A small step from a random pose (progress or not, collisions with the wire).
            2 | 3 => {
                let q: Vec<f64> = q_l
                    .iter()
                    .map(|x| x + rng.random_range(-0.05..0.05))
                    .collect();
                json!({ "q_l": q_l, "q": q })
            }
            // Another goal and other wires.
            _ => json!({
                "q_l": q_l, "q": q_rand(&mut rng, 6.0), "q_g": q_rand(&mut rng, 6.0),
                "wires": [[p_rand(&mut rng), p_rand(&mut rng)]],
            }),
        };
        lines.push(line);
    }
    let (a, b) = both("reward", &lines);
    check_all("reward", &lines, &a, &b);
    for kind in ["success", "out_of_range", "collision", "none"] {
        let n = a.iter().filter(|v| v["kind"] == kind).count();
        assert!(n >= 5, "kind {kind} exercised only {n} times");
    }
}
