//! Fitness (SPEC §4) and reward (SPEC §5) of the float64 model, on the paper scenario.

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
