//! Fitness (SPEC §4) and reward (SPEC §5) of the float64 model, on the paper scenario.

mod common;

use psac::model::{self, evaluate_fitness, step_reward, RewardKind, JOINTS};
use psac::Config;

fn paper() -> Config {
    Config::load(None, &[]).expect("defaults are valid")
}

/// A collision-free decision vector for the paper scenario (found by random search; its
/// clearance is 2.36 cm, set by the goal pose itself).
const FREE_X: [f64; 7] = [
    -0.0010819802803581375,
    0.0025683486275778107,
    0.00029729899825799676,
    -0.0012895699649747,
    0.0015327505540876241,
    0.0019225619202706164,
    5.0,
];

#[test]
fn straight_path_collides_and_scores_zero() {
    // a6 = 0: the straight joint-space path passes through the wire (SPEC §2).
    let r = evaluate_fitness(
        &paper().fitness_params(),
        &[0.0f64, 0.0, 0.0, 0.0, 0.0, 0.0, 3.0],
    );
    assert_eq!(r.f_ob, 0);
    assert_eq!(r.f, 0.0);
    assert!(r.f.is_sign_positive(), "f must be +0, not -0");
    assert!(r.min_clearance < -9.0, "min clearance {}", r.min_clearance);
}

#[test]
fn free_path_scores_negative_eq10() {
    let p = paper().fitness_params();
    let r = evaluate_fitness(&p, &FREE_X);
    assert_eq!(r.f_ob, 1);
    assert!(r.min_clearance > 0.0);
    let want = -1.0 / (1.0 * r.sum_dtheta + 0.01 * r.path_length);
    assert_eq!(r.f, want);
    assert!(r.f < 0.0);
    let sum: f64 = r.dtheta.iter().sum();
    assert!((sum - r.sum_dtheta).abs() < 1e-15);
    // Δθ_i can never be below the net joint travel.
    for i in 0..JOINTS {
        assert!(r.dtheta[i] >= (p.goal[i] - p.start[i]).abs() - 1e-12);
    }
}

#[test]
fn open_straight_path_is_the_net_travel() {
    // No wire: the rest-to-rest quintic is monotone, so Δθ_i = |q_g − q_s| exactly, and the
    // end effector path is at least the chord between [50,0,0] and [0,50,0].
    let mut p = paper().fitness_params();
    p.wires.clear();
    let r = evaluate_fitness(&p, &[0.0f64, 0.0, 0.0, 0.0, 0.0, 0.0, 2.5]);
    assert_eq!(r.f_ob, 1);
    assert!(r.min_clearance.is_infinite());
    for i in 0..JOINTS {
        assert!((r.dtheta[i] - (p.goal[i] - p.start[i]).abs()).abs() < 1e-12);
    }
    assert!(r.path_length >= 50.0 * 2f64.sqrt() - 0.02);
    assert!((r.f + 1.0 / (r.sum_dtheta + 0.01 * r.path_length)).abs() < 1e-15);
}

#[test]
fn duration_only_retimes_the_path() {
    // SPEC §3: the shape depends on a6·T⁶ alone, so scaling a6 by (T/T')⁶ gives the same f.
    let p = paper().fitness_params();
    let mut x2 = FREE_X;
    let (t1, t2) = (5.0f64, 3.0f64);
    for a in x2.iter_mut().take(JOINTS) {
        *a *= (t1 / t2).powi(6);
    }
    x2[JOINTS] = t2;
    let a = evaluate_fitness(&p, &FREE_X);
    let b = evaluate_fitness(&p, &x2);
    assert!((a.f - b.f).abs() < 1e-12 * a.f.abs(), "{} vs {}", a.f, b.f);
}

#[test]
fn graded_penalty_orders_colliding_paths() {
    let mut p = paper().fitness_params();
    p.penalty = 0.1;
    let deep = evaluate_fitness(&p, &[0.0f64, 0.0, 0.0, 0.0, 0.0, 0.0, 3.0]);
    assert_eq!(deep.f_ob, 0);
    assert!((deep.f - 0.1 * -deep.min_clearance).abs() < 1e-15);
    let free = evaluate_fitness(&p, &FREE_X);
    assert_eq!(
        free.f,
        evaluate_fitness(&paper().fitness_params(), &FREE_X).f
    );
}

#[test]
fn f32_twin_matches_reference() {
    let p = paper().fitness_params();
    let a = evaluate_fitness(&p, &FREE_X);
    let b = evaluate_fitness(&p, &FREE_X.map(|x| x as f32));
    assert_eq!(a.f_ob, b.f_ob);
    assert!(((a.f - b.f as f64) / a.f).abs() < 1e-4);
}

fn reward(q_l: [f64; 6], q: [f64; 6]) -> model::StepOutcome {
    let c = paper();
    step_reward(&c.reward_params(), &q_l, &q, &c.goal(), &c.wires())
}

#[test]
fn reward_success() {
    let g = paper().goal();
    let mut q = g;
    q[0] += 0.03; // ‖q − q_g‖ = 0.03 < ε = 0.05
    let out = reward(g, q);
    assert_eq!(out.kind, RewardKind::Success);
    assert_eq!(out.reward, 200.0);
    assert!(out.terminated);
    // Exactly at ε is not a success (strict).
    let c = paper();
    let mut p = c.reward_params();
    p.success_tolerance = (q[0] - g[0]).abs();
    let out = step_reward(&p, &g, &q, &g, &c.wires());
    assert_eq!(out.kind, RewardKind::None);
}

#[test]
fn reward_out_of_range() {
    let s = paper().start();
    let mut q = s;
    q[1] = std::f64::consts::TAU; // |q| ≥ 2π
    let out = reward(s, q);
    assert_eq!(out.kind, RewardKind::OutOfRange);
    assert_eq!(out.reward, -100.0);
    assert!(out.terminated);
    q[1] = -7.0;
    assert_eq!(reward(s, q).kind, RewardKind::OutOfRange);
}

#[test]
fn reward_collision() {
    // The straight path's midpoint goes through the wire.
    let c = paper();
    let (s, g) = (c.start(), c.goal());
    let mid: [f64; 6] = std::array::from_fn(|i| 0.5 * (s[i] + g[i]));
    let out = reward(s, mid);
    assert_eq!(out.kind, RewardKind::Collision);
    assert_eq!(out.reward, -100.0);
    assert!(out.terminated);
    assert!(out.distance.iter().any(|&d| d < 10.0), "{:?}", out.distance);
}

#[test]
fn reward_progress_and_no_progress() {
    let c = paper();
    let (s, g) = (c.start(), c.goal());
    // One α_s step of joint 1 towards the goal (joint 1 is 1.5708 away, α_1 = 5/0.5 = 10).
    let mut q = s;
    q[0] += 0.05;
    let out = reward(s, q);
    assert_eq!(out.kind, RewardKind::None);
    assert!(!out.terminated);
    let e_l = s[0] - g[0];
    let e = q[0] - g[0];
    let alpha = 5.0 / (e.abs() / std::f64::consts::PI).clamp(0.08, 1.0);
    // Joint 6 is also off goal but does not move: it contributes 0.
    assert!(
        (out.reward - alpha * (e_l * e_l - e * e)).abs() < 1e-12,
        "{}",
        out.reward
    );
    assert!(out.reward > 0.0);
    // The step back: r_q < 0, plus r⁻ = −1.
    let back = reward(q, s);
    let alpha_b = 5.0 / (e_l.abs() / std::f64::consts::PI).clamp(0.08, 1.0);
    assert!((back.reward - (alpha_b * (e * e - e_l * e_l) - 1.0)).abs() < 1e-12);
    // Standing still: r_q = 0 counts as no progress.
    assert_eq!(reward(s, s).reward, -1.0);
    // Near the goal the guidance saturates at 5 / 0.08.
    let mut near = g;
    near[0] += 0.2;
    let mut nearer = g;
    nearer[0] += 0.15;
    let r = reward(near, nearer).reward;
    let want = (5.0 / 0.08) * (0.2f64 * 0.2 - 0.15 * 0.15);
    assert!((r - want).abs() < 1e-12, "{r} vs {want}");
}

#[test]
fn reward_order_success_before_range() {
    // A goal at the joint limit edge: success is checked first.
    let c = paper();
    let mut p = c.reward_params();
    p.q_max[0] = c.goal()[0];
    let out = step_reward(&p, &c.goal(), &c.goal(), &c.goal(), &c.wires());
    assert_eq!(out.kind, RewardKind::Success);
}

/// Runs `psac model <args>` with raw bytes on stdin; returns the exit code, the output lines as
/// JSON and stderr.
fn model_stream(args: &[&str], input: &[u8]) -> (Option<i32>, Vec<serde_json::Value>, String) {
    let mut all = vec!["model"];
    all.extend_from_slice(args);
    let out = common::run_bytes(env!("CARGO_BIN_EXE_psac"), &all, input);
    let lines = String::from_utf8(out.stdout)
        .expect("psac writes UTF-8")
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{l}: {e}")))
        .collect();
    (
        out.status.code(),
        lines,
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

const FK_GOOD: &[u8] = b"{\"q\":[2.8369,2.1575,0.4422,0,0.5419,-0.3047]}";

fn bad_byte_between_good_lines(args: &[&str]) {
    let mut input = Vec::new();
    input.extend_from_slice(FK_GOOD);
    input.extend_from_slice(b"\n{\"q\":[0,0,\xff\xfe,0,0,0]}\n");
    input.extend_from_slice(FK_GOOD);
    input.extend_from_slice(b"\r\n");
    let (code, lines, err) = model_stream(args, &input);
    assert_eq!(code, Some(0), "{args:?}: {err}");
    assert_eq!(lines.len(), 3, "{args:?}: {lines:?}");
    let e = lines[1]["error"].as_str().expect("an error line");
    assert!(e.contains("not UTF-8") && e.contains("index 10"), "{e}");
    for l in [&lines[0], &lines[2]] {
        let p6 = &l["points"][6];
        assert!((p6[0].as_f64().unwrap() - 50.0).abs() < 0.01, "{l}");
    }
}

#[test]
fn model_stream_goes_on_after_a_non_utf8_line() {
    bad_byte_between_good_lines(&["fk"]);
}

/// The batched kernel path read all lines at once and printed nothing for one bad byte.
#[test]
fn model_stream_goes_on_after_a_non_utf8_line_on_the_device() {
    bad_byte_between_good_lines(&["fk", "--device", "software"]);
}

#[test]
fn model_overflow_is_an_error_line_naming_the_field() {
    let segdist = b"{\"p1\":[0,0,0],\"q1\":[10,0,0],\"p2\":[2,3,4],\"q2\":[12,3,4]}\n\
{\"p1\":[1e200,0,0],\"q1\":[-1e200,0,0],\"p2\":[0,1e200,0],\"q2\":[0,-1e200,1]}\n\
{\"p1\":[0,0,0],\"q1\":[10,0,0],\"p2\":[2,3,4],\"q2\":[12,3,4]}\n";
    let (code, lines, err) = model_stream(&["segdist"], segdist);
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(lines.len(), 3);
    assert_eq!(lines[0]["distance"], 5.0);
    // Coordinates whose squares overflow are refused before anything is computed.
    let e = lines[1]["error"]
        .as_str()
        .expect("an error, not a null distance");
    assert!(
        e.starts_with("p1[0] = 1e200: must be a finite coordinate"),
        "{e}"
    );
    assert_eq!(lines[2]["distance"], 5.0);

    let sextic = b"{\"theta0\":0,\"dtheta0\":0,\"ddtheta0\":0,\"thetaT\":1,\"dthetaT\":0,\"ddthetaT\":0,\"a6\":0,\"T\":2,\"t\":[1.0,1e100]}\n";
    let (_, lines, _) = model_stream(&["sextic"], sextic);
    let e = lines[0]["error"]
        .as_str()
        .expect("an error, not a null theta");
    assert!(
        e.contains("theta[1] = inf is not a finite number in float64"),
        "{e}"
    );

    // q_l far away: r_q overflows (it was `"reward": null`).
    let reward = b"{\"q_l\":[1e200,2.1575,0.4422,0,0.5419,1.2661],\"q\":[4.0,2.1575,0.4422,0,0.5419,1.2661]}\n";
    let (_, lines, _) = model_stream(&["reward"], reward);
    let e = lines[0]["error"]
        .as_str()
        .expect("an error, not a null reward");
    assert!(e.starts_with("numeric overflow: reward = "), "{e}");

    // A fitness line whose Δθ sum overflows.
    let (_, lines, _) = model_stream(&["fitness"], b"{\"x\":[1e307,1e307,1e307,0,0,0,5]}\n");
    let e = lines[0]["error"].as_str().expect("an error line");
    assert!(e.starts_with("numeric overflow: "), "{e}");

    // A distance that is infinite because there are no wires stays null, as documented.
    let (_, lines, _) = model_stream(&["fitness"], b"{\"x\":[0,0,0,0,0,0,3],\"wires\":[]}\n");
    assert!(lines[0]["min_clearance"].is_null(), "{}", lines[0]);
    assert!(lines[0]["f"].as_f64().unwrap() < 0.0);
}

#[test]
fn model_fitness_names_the_real_reason() {
    let input = b"{\"x\":[0,0,0,0,0,0,1e300]}\n{\"x\":[0,0,0,0,0,0,1e-70]}\n\
{\"x\":[0,0,0,0,0,0,3],\"q_g\":[2.8369,2.1575,0.4422,0,0.5419,-0.3047]}\n\
{\"x\":[0,0,0,0,0,0,3]}\n";
    let (code, lines, err) = model_stream(&["fitness"], input);
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(lines.len(), 4);
    let e = lines[0]["error"].as_str().unwrap();
    assert!(
        e.starts_with("x[6] = T = 1e300: too large: the sextic needs T⁶, which overflows float64"),
        "{e}"
    );
    assert!(!e.contains("q_s equals q_g"), "{e}");
    let e = lines[1]["error"].as_str().unwrap();
    assert!(e.starts_with("x[6] = T = 1e-70: too small"), "{e}");
    // q_s = q_g (and a6 = 0) is still refused for that reason.
    let e = lines[2]["error"].as_str().unwrap();
    assert!(e.contains("q_s equals q_g"), "{e}");
    assert_eq!(lines[3]["f_ob"], 0);
}
