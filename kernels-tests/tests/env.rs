//! `env` kernel vs its CPU twin (`psac::env::cpu::CpuEnv`, rayon over the float64 model).
//!
//! Tolerances (the device keeps q in float32 and drifts ~1e-5 rad over an episode against the
//! float64 twin): q, q_l, q_g 2e-4 rad; d, d_l 0.02 cm (∂d/∂q ≤ ~90 cm/rad); rewards 0.02 +
//! 1e-3 relative; episode returns 0.5 + 1e-3 relative. Kinds, terminations and truncations
//! must be identical, except where the float64 state is within 1e-3 of a decision boundary
//! (success radius, joint limit, clearance threshold): such an instance is set aside from then
//! on, and set-aside instances must stay rare.

#![allow(clippy::needless_range_loop)] // instances index several parallel arrays

use kernels_tests::{ctx, rng, SIZES};
use psac::config::Config;
use psac::env::gpu::GpuEnv;
use psac::env::{cpu::CpuEnv, EnvSetup, StepBatch, VecEnv};
use psac::model::{link_clearance, RewardKind, JOINTS};
use psac::model::{MARGIN_GRADIENT, OBS, WIRE_VECTORS};
use rand::Rng;

fn setup(sets: &[&str], n: usize) -> EnvSetup {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let c = Config::load(None, &sets).unwrap();
    EnvSetup::new(&c, &psac::problem::Problem::resolve(&c).unwrap(), n)
}

/// Distance of instance i's float64 next state to the nearest decision boundary, in
/// scenario `scenario`.
fn boundary_gap(s: &EnvSetup, scenario: u32, cpu_next: &[f64]) -> f64 {
    let sc = &s.scenarios[scenario as usize];
    let q: [f64; JOINTS] = std::array::from_fn(|j| cpu_next[j]);
    let r = &s.reward;
    let err = q
        .iter()
        .zip(&sc.goal)
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f64>()
        .sqrt();
    let mut gap = (err - r.success_tolerance).abs();
    for j in 0..JOINTS {
        gap = gap
            .min((q[j] - r.q_min[j]).abs())
            .min((q[j] - r.q_max[j]).abs());
    }
    let c = link_clearance(
        &r.robot.joint_points(&q),
        &sc.wires,
        r.link_radius,
        r.safety_margin,
    );
    for m in c.margin {
        gap = gap.min(m.abs());
    }
    gap
}

fn close(a: f32, b: f32, abs: f32, rel: f32) -> bool {
    a.is_finite() && (a - b).abs() <= abs + rel * b.abs()
}

/// The kernel's observation against the twin's, in scenario `sc`: 2e-4 on joint values,
/// 0.02 cm on distances, and on the extended observation's wire vectors 0.02 cm + 1e-3 of the
/// vector's length (float32 may keep another of two candidates equally near to its precision;
/// see the segdist test), except on a link whose two nearest wires are equally near to 0.05 cm
/// (in float64 at the twin's q), where either wire's vector is right; on the gradient
/// observation's margin gradient 0.05 cm/rad + 2e-3 of its value, divided by the sine of the
/// angle of the tightest link–wire pair (at least 0.1: `tightest_sin`), except where it is
/// ill-defined to float32 precision (`gradient_ambiguous`).
fn obs_close(s: &EnvSetup, scenario: u32, g: &[f32], c: &[f32]) -> Result<(), String> {
    let sc = &s.scenarios[scenario as usize];
    if g.len() != c.len() {
        return Err(format!("{} values vs {}", g.len(), c.len()));
    }
    let tie = |link: usize| {
        let q: [f64; JOINTS] = std::array::from_fn(|j| c[j] as f64);
        let pts = s.reward.robot.joint_points(&q);
        let mut d: Vec<f64> = sc
            .wires
            .iter()
            .map(|w| {
                let (a, b) = (psac::model::v3(w.from), psac::model::v3(w.to));
                psac::model::segment_distance(pts[link], pts[link + 1], a, b)
                    - (s.reward.link_radius + w.radius + s.reward.safety_margin)
            })
            .collect();
        d.sort_by(f64::total_cmp);
        d.len() > 1 && d[1] - d[0] < 0.05
    };
    for k in 0..g.len() {
        let tol = if k >= OBS + WIRE_VECTORS {
            let q: [f64; JOINTS] = std::array::from_fn(|j| c[j] as f64);
            // The gradient is linear in the tightest pair's nearest point on the link, which
            // float32 places less well the nearer the pair is to parallel (its error grows as
            // 1 / sin of the angle between them): seen at sin 0.21, 28.90 vs 28.79.
            let tol = (0.05 + 2e-3 * c[k].abs()) / tightest_sin(s, sc, &q).max(0.1) as f32;
            if !close(g[k], c[k], tol, 0.0) && gradient_ambiguous(s, sc, &q, 0.05) {
                continue;
            }
            tol
        } else if k >= OBS {
            let link = (k - OBS) / 3;
            let u = &c[OBS + 3 * link..OBS + 3 * link + 3];
            let tol = 0.02 + 1e-3 * u.iter().map(|x| x * x).sum::<f32>().sqrt();
            if !close(g[k], c[k], tol, 0.0) && tie(link) {
                continue;
            }
            tol
        } else if k >= 3 * JOINTS {
            0.02
        } else {
            2e-4
        };
        if !close(g[k], c[k], tol, 0.0) {
            return Err(format!("obs[{k}]: {} vs {}", g[k], c[k]));
        }
    }
    Ok(())
}

/// The sine of the angle between the tightest link–wire pair's axes at `q` (1 with no wire, or
/// for a zero-length link).
fn tightest_sin(s: &EnvSetup, sc: &psac::problem::scenario::Scenario, q: &[f64; JOINTS]) -> f64 {
    use psac::model::{segment_distance, v3};
    let r = &s.reward;
    let pts = r.robot.joint_points(q);
    let mut best = (f64::INFINITY, 1.0);
    for i in 0..JOINTS {
        for w in &sc.wires {
            let (a, b) = (v3(w.from), v3(w.to));
            let m = segment_distance(pts[i], pts[i + 1], a, b) - (r.link_radius + w.radius);
            let (l, d) = (pts[i + 1] - pts[i], b - a);
            let sin = if l.norm() > 0.0 && d.norm() > 0.0 {
                l.cross(&d).norm() / (l.norm() * d.norm())
            } else {
                1.0
            };
            if m < best.0 {
                best = (m, sin);
            }
        }
    }
    best.1
}

/// Whether the margin gradient at `q` is ill-defined to float32 precision: another link–wire
/// pair within `tie` cm of the smallest margin that would give another gradient (either may
/// set it), the tightest pair's axes within 0.05 cm of meeting (its direction turns on a
/// hair), or within 0.1 rad of parallel: its nearest point on the link then moves by about
/// ε / sin² for a distance error ε, and float32 distances at tens of cm carry ε ~ 1e-3 cm
/// after a hundred float32 steps, so at sin < 0.1 the gradient can move by more than its
/// tolerance (seen: sin 0.079, nearest points 0.3 cm apart, gradients −50.2 vs −49.9).
fn gradient_ambiguous(
    s: &EnvSetup,
    sc: &psac::problem::scenario::Scenario,
    q: &[f64; JOINTS],
    tie: f64,
) -> bool {
    use psac::model::{joint_axis, segment_closest, v3};
    let r = &s.reward;
    let kin = r.robot.kinematics(q);
    let pts = kin.points;
    // Per link and wire: (margin, |u|, sin of the angle between the axes, the gradient it
    // would give).
    let mut pairs = Vec::new();
    for i in 0..JOINTS {
        for w in &sc.wires {
            let (a, b) = (v3(w.from), v3(w.to));
            let (p, u) = segment_closest(pts[i], pts[i + 1], a, b);
            let (l, d) = (pts[i + 1] - pts[i], b - a);
            let sin = if l.norm() > 0.0 {
                l.cross(&d).norm() / (l.norm() * d.norm())
            } else {
                1.0
            };
            let m = u.norm() - (r.link_radius + w.radius + r.safety_margin);
            let g: [f64; JOINTS] = std::array::from_fn(|j| {
                if j <= i && u.norm() > 0.0 {
                    (-u / u.norm()).dot(&joint_axis(&kin, j).cross(&(p - pts[j])))
                } else {
                    0.0
                }
            });
            pairs.push((m, u.norm(), sin, g));
        }
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let Some((m0, d, sin, g0)) = pairs.first() else {
        return false;
    };
    let norm = |g: &[f64; JOINTS]| g.iter().map(|x| x * x).sum::<f64>().sqrt();
    // Another pair as tight to `tie` cm whose gradient differs (links that meet the wire at
    // one point, a link's end and the next one's start, give the same gradient).
    let rival = pairs[1..].iter().any(|(m1, _, _, g1)| {
        let diff: [f64; JOINTS] = std::array::from_fn(|j| g1[j] - g0[j]);
        m1 - m0 < tie && norm(&diff) > 1e-3 * (1.0 + norm(g0))
    });
    rival || *d < 0.05 || *sin < 0.1
}

/// Compares one step; returns the instances to set aside (boundary cases). `scenarios` are
/// the instances' scenarios during the step.
fn compare(
    s: &EnvSetup,
    scenarios: &[u32],
    g: &StepBatch,
    c: &StepBatch,
    live: &[bool],
    step: usize,
) -> Vec<usize> {
    let mut aside = Vec::new();
    for i in 0..s.num_envs() {
        if !live[i] {
            continue;
        }
        let ctx = |m: String| format!("step {step} instance {i}: {m}");
        if g.kind[i] != c.kind[i]
            || g.terminated[i] != c.terminated[i]
            || g.truncated[i] != c.truncated[i]
        {
            let next64: Vec<f64> = c.next_obs[i].iter().map(|&x| f64::from(x)).collect();
            let gap = boundary_gap(s, scenarios[i], &next64);
            assert!(
                gap < 1e-3,
                "{}",
                ctx(format!(
                    "kind {:?} vs {:?} far from any boundary (gap {gap})",
                    g.kind[i], c.kind[i]
                ))
            );
            aside.push(i);
            continue;
        }
        obs_close(s, scenarios[i], &g.next_obs[i], &c.next_obs[i])
            .unwrap_or_else(|e| panic!("{}", ctx(format!("next_obs {e}"))));
        // After a reset the observation is of the next scenario.
        let now = match c.episode[i] {
            Some(_) => s.next_scenario(scenarios[i]),
            None => scenarios[i],
        };
        obs_close(s, now, &g.obs[i], &c.obs[i])
            .unwrap_or_else(|e| panic!("{}", ctx(format!("obs {e}"))));
        if !close(g.reward[i], c.reward[i], 0.02, 1e-3) {
            // The no-progress penalty r⁻ applies when r_q ≤ 0: at r_q ≈ 0 the two may differ by
            // exactly r⁻ (a boundary of its own); the episode returns then differ by r⁻ too.
            let r_minus = s.reward.terms.reward_no_progress as f32;
            let base = |r: f32| {
                if (r - r_minus).abs() < 1e-3 {
                    r - r_minus
                } else {
                    r
                }
            };
            // With other terms in the reward (the proximity penalty) the progress term is not
            // the whole reward: the two then differ by exactly r⁻.
            let by_r_minus = ((g.reward[i] - c.reward[i]).abs() - r_minus.abs()).abs() < 1e-3;
            let boundary =
                by_r_minus || (base(g.reward[i]).abs() < 1e-3 && base(c.reward[i]).abs() < 1e-3);
            assert!(
                boundary,
                "{}",
                ctx(format!("reward {} vs {}", g.reward[i], c.reward[i]))
            );
            aside.push(i);
            continue;
        }
        match (g.episode[i], c.episode[i]) {
            (None, None) => {}
            (Some(a), Some(b)) => {
                assert_eq!(a.length, b.length, "{}", ctx("episode length".into()));
                assert_eq!(a.outcome, b.outcome);
                assert!(
                    close(a.ret, b.ret, 0.5, 1e-3),
                    "{}",
                    ctx(format!("return {} vs {}", a.ret, b.ret))
                );
            }
            (a, b) => panic!("{}", ctx(format!("episode {a:?} vs {b:?}"))),
        }
    }
    aside
}

#[test]
fn env_should_match_cpu_twin_over_1000_steps_with_resets() {
    let mut rng = rng(10);
    let n = 4096;
    let s = setup(&["scenario.count=64", "scenario.distribution=random"], n);
    let mut gpu = GpuEnv::new(ctx(), s.clone()).unwrap();
    let mut cpu = CpuEnv::new(s.clone());
    let mut live = vec![true; n];
    let mut episodes = std::collections::BTreeMap::<&str, usize>::new();
    let mut obs = cpu.observations();
    for step in 0..1000 {
        // Random actions, beyond the action space too (they are clipped); every 16th instance
        // drifts on joint 2 (it leaves the range), every 16th + 1 heads for its goal (success).
        let actions: Vec<[f32; JOINTS]> = (0..n)
            .map(|i| {
                let mut a: [f32; JOINTS] = std::array::from_fn(|_| rng.random_range(-1.2..1.2f32));
                match i % 16 {
                    0 => a[1] = rng.random_range(0.5..1.2),
                    1 => {
                        a = std::array::from_fn(|j| {
                            ((obs[i][2 * JOINTS + j] - obs[i][j]) / 0.05).clamp(-1.0, 1.0)
                        })
                    }
                    _ => {}
                }
                a
            })
            .collect();
        let before = cpu.scenarios().to_vec();
        let g = gpu.step(&actions);
        let c = cpu.step(&actions);
        for i in compare(&s, &before, &g, &c, &live, step) {
            live[i] = false;
        }
        for e in c.episode.iter().flatten() {
            *episodes.entry(e.outcome.name()).or_default() += 1;
        }
        obs = c.obs.clone();
    }
    let aside = live.iter().filter(|l| !**l).count();
    eprintln!("episodes by end: {episodes:?}; set aside: {aside}");
    assert!(
        aside * 100 <= n,
        "{aside} of {n} instances hit a decision boundary"
    );
    assert!(
        episodes.get("collision").copied().unwrap_or(0) > 100,
        "resets after collisions: {episodes:?}"
    );
    assert!(
        episodes.get("timeout").copied().unwrap_or(0) > 100,
        "resets after time-outs: {episodes:?}"
    );
    assert!(
        episodes.get("out_of_range").copied().unwrap_or(0) > 100,
        "out-of-range episodes: {episodes:?}"
    );
    assert!(
        episodes.get("success").copied().unwrap_or(0) > 100,
        "successful episodes: {episodes:?}"
    );
}

#[test]
fn env_should_match_cpu_twin_at_every_size() {
    let mut rng = rng(11);
    for n in SIZES {
        let s = setup(&["scenario.count=7", "scenario.distribution=random"], n);
        let mut gpu = GpuEnv::new(ctx(), s.clone()).unwrap();
        let mut cpu = CpuEnv::new(s.clone());
        let mut live = vec![true; n];
        for step in 0..3 {
            let actions: Vec<[f32; JOINTS]> = (0..n)
                .map(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.0f32)))
                .collect();
            let before = cpu.scenarios().to_vec();
            let (g, c) = (gpu.step(&actions), cpu.step(&actions));
            assert_eq!(g.next_obs.len(), n);
            let aside = compare(&s, &before, &g, &c, &live, step);
            assert!(
                aside.len() <= n / 1000,
                "n = {n}: {} boundary cases",
                aside.len()
            );
            for i in aside {
                live[i] = false;
            }
        }
    }
}

#[test]
fn instances_cycle_through_more_scenarios_than_instances_as_the_cpu_twin_does() {
    // 16 instances, 100 scenarios, 4-step episodes: every reset moves an instance 16
    // scenarios on (mod 100), on the device as on the CPU; the observation after a reset
    // holds the new scenario's start and goal.
    let mut rng = rng(12);
    let n = 16;
    let s = setup(
        &[
            "scenario.count=100",
            "scenario.distribution=random",
            "env.max_episode_steps=4",
        ],
        n,
    );
    assert_eq!(s.scenario_stride, 16);
    let mut gpu = GpuEnv::new(ctx(), s.clone()).unwrap();
    let mut cpu = CpuEnv::new(s.clone());
    let mut live = vec![true; n];
    let mut played = std::collections::BTreeSet::new();
    let mut expect: Vec<u32> = s.scenario_of.clone();
    for step in 0..120 {
        played.extend(cpu.scenarios().iter().copied());
        assert_eq!(cpu.scenarios(), &expect[..], "step {step}");
        let actions: Vec<[f32; JOINTS]> = (0..n)
            .map(|_| std::array::from_fn(|_| rng.random_range(-0.2..0.2f32)))
            .collect();
        let before = cpu.scenarios().to_vec();
        let (g, c) = (gpu.step(&actions), cpu.step(&actions));
        for i in compare(&s, &before, &g, &c, &live, step) {
            live[i] = false;
        }
        for i in 0..n {
            if c.episode[i].is_some() {
                expect[i] = (expect[i] + 16) % 100;
                if !live[i] {
                    continue;
                }
                let sc = &s.scenarios[expect[i] as usize];
                for j in 0..JOINTS {
                    assert_eq!(g.obs[i][j], sc.start[j] as f32, "step {step} instance {i}");
                    assert_eq!(g.obs[i][2 * JOINTS + j], sc.goal[j] as f32);
                }
            }
        }
        // The device's scenarios are the CPU's, step by step.
        let on_device = VecEnv::save_state(&mut gpu).scenarios;
        for i in (0..n).filter(|&i| live[i]) {
            assert_eq!(on_device[i], cpu.scenarios()[i], "step {step} instance {i}");
        }
    }
    assert!(
        live.iter().filter(|&&l| !l).count() <= 1,
        "boundary cases stay rare"
    );
    assert_eq!(played.len(), 100, "every scenario is played");
    // A checkpoint carries the scenarios: a restored env goes on where the first one is.
    let state = VecEnv::save_state(&mut gpu);
    let mut back = GpuEnv::new(ctx(), s.clone()).unwrap();
    assert_ne!(VecEnv::save_state(&mut back).scenarios, state.scenarios);
    back.restore_state(&state).unwrap();
    let a: Vec<[f32; JOINTS]> = vec![[0.1; JOINTS]; n];
    let (x, y) = (gpu.step(&a), back.step(&a));
    assert_eq!(x.obs, y.obs);
    let moved: Vec<u32> = (0..n)
        .map(|i| match x.episode[i] {
            Some(_) => s.next_scenario(state.scenarios[i]),
            None => state.scenarios[i],
        })
        .collect();
    assert_eq!(VecEnv::save_state(&mut back).scenarios, moved);
    // A saved scenario beyond this run's count is refused, naming scenario.count.
    let mut bad = state.clone();
    bad.scenarios[3] = 100;
    let e = back.restore_state(&bad).unwrap_err();
    assert_eq!(e.field, "scenario.count");
}

#[test]
fn env_reward_branches_and_reset() {
    // The paper scenario with α_s = 5, so that one step can reach every branch: instance 0
    // steps onto the goal, 1 out of range, 2 into the wire (the straight path's midpoint), 3
    // towards the goal (progress), 4 stands still (no progress), 5 is clipped (3 → 1).
    let s = setup(&["env.step_size=5.0"], 6);
    let (q_s, q_g) = (s.scenarios[0].start, s.scenarios[0].goal);
    let mut gpu = GpuEnv::new(ctx(), s.clone()).unwrap();
    let mut cpu = CpuEnv::new(s.clone());
    let frac =
        |f: f64| -> [f32; 6] { std::array::from_fn(|j| (f * (q_g[j] - q_s[j]) / 5.0) as f32) };
    let actions = vec![
        frac(1.0),
        [0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
        frac(0.5),
        [0.01, 0.0, 0.0, 0.0, 0.0, 0.0],
        [0.0; 6],
        [3.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    ];
    let g = gpu.step(&actions);
    let c = cpu.step(&actions);
    assert_eq!(g.kind, c.kind);
    use RewardKind::*;
    assert_eq!(
        g.kind,
        vec![Success, OutOfRange, Collision, None, None, OutOfRange]
    );
    assert_eq!(g.reward[0], 200.0);
    assert_eq!(g.reward[1], -100.0);
    assert_eq!(g.reward[2], -100.0);
    assert!(g.reward[3] > 0.0 && !g.terminated[3] && !g.truncated[3]);
    assert!((g.reward[3] - c.reward[3]).abs() < 1e-3);
    assert_eq!(g.reward[4], -1.0);
    assert_eq!(g.terminated, vec![true, true, true, false, false, true]);
    // The clipped action moved joint 1 by exactly α_s · 1.
    assert!(
        (g.next_obs[5][0] - (q_s[0] + 5.0) as f32).abs() < 1e-5,
        "{}",
        g.next_obs[5][0]
    );
    // Finished instances restart from q_s, their true final observation kept in next_obs.
    for i in [0, 1, 2, 5] {
        for j in 0..JOINTS {
            assert_eq!(g.obs[i][j], q_s[j] as f32);
            assert_eq!(g.obs[i][JOINTS + j], q_s[j] as f32);
            assert_eq!(g.obs[i][2 * JOINTS + j], q_g[j] as f32);
        }
        assert_eq!(g.episode[i].unwrap().length, 1);
        obs_close(&s, 0, &g.next_obs[i], &c.next_obs[i]).unwrap();
        obs_close(&s, 0, &g.obs[i], &c.obs[i]).unwrap();
    }
    // The reset observation's distances are the start's (d = d_l).
    assert_eq!(&g.obs[0][3 * JOINTS..4 * JOINTS], &g.obs[0][4 * JOINTS..]);
    // Ongoing instances carry on: q_l is the previous q, d_l the previous d.
    let g2 = gpu.step(&[[0.0; 6]; 6]);
    assert_eq!(
        &g2.next_obs[3][JOINTS..2 * JOINTS],
        &g.next_obs[3][..JOINTS]
    );
    assert_eq!(
        &g2.next_obs[3][4 * JOINTS..],
        &g.next_obs[3][3 * JOINTS..4 * JOINTS]
    );
    assert_eq!(g2.episode[3], Option::None);
}

#[test]
fn open_scenario_observes_the_distance_cap_and_times_out() {
    let s = setup(&["scenario.wires=[]", "env.max_episode_steps=3"], 2);
    let mut gpu = GpuEnv::new(ctx(), s.clone()).unwrap();
    let obs = gpu.observations();
    assert!(
        obs[0][3 * JOINTS..].iter().all(|&d| d == 200.0),
        "{:?}",
        &obs[0][18..]
    );
    let still = vec![[0.0f32; 6]; 2];
    gpu.step(&still);
    gpu.step(&still);
    let last = gpu.step(&still);
    assert!(
        last.truncated[0] && !last.terminated[0],
        "a time-out truncates"
    );
    assert_eq!(
        last.episode[0].unwrap().outcome,
        psac::env::Outcome::Timeout
    );
    assert_eq!(last.episode[0].unwrap().length, 3);
    assert!((last.episode[0].unwrap().ret + 3.0).abs() < 1e-6);
    // Extended, with no wire: the capped distances, then zero vectors, at the start, after a
    // step and after a reset (the poisoned buffers are all written).
    // The gradient observation likewise gives a zero margin gradient.
    for (observation, width) in [
        ("extended", OBS + WIRE_VECTORS),
        ("gradient", OBS + WIRE_VECTORS + MARGIN_GRADIENT),
    ] {
        let set = format!("env.observation={observation}");
        let s = setup(
            &["scenario.wires=[]", "env.max_episode_steps=1", set.as_str()],
            2,
        );
        let mut gpu = GpuEnv::new(ctx(), s).unwrap();
        let obs = gpu.observations();
        assert_eq!(obs.width(), width);
        let b = gpu.step(&still);
        for o in [&obs[1], &b.next_obs[1], &b.obs[1]] {
            assert!(o[3 * JOINTS..OBS].iter().all(|&d| d == 200.0), "{o:?}");
            assert!(o[OBS..].iter().all(|&v| v == 0.0), "{o:?}");
        }
    }
}

#[test]
fn extended_observation_matches_the_float64_model_on_the_device_and_in_the_twin() {
    // 1024 instances over 64 random scenarios (1–3 wires), 300 random steps with resets. The
    // extended observation's first 30 values are the paper's (a twin observing the paper's
    // alone, driven alike, gives them exactly); its wire vectors are the float64 model's
    // `link_wire_vectors` at the twin's float64 state (to float32 rounding); the kernel's
    // observations agree with the twin's (`obs_close`), resets included.
    use psac::model::{link_wire_vectors, WIRE_VECTORS};
    let mut rng = rng(13);
    let n = 1024;
    let sets = [
        "scenario.count=64",
        "scenario.distribution=random",
        "env.observation=extended",
        "reward.proximity_penalty=3",
    ];
    let s = setup(&sets, n);
    let paper = setup(&sets[..2], n);
    assert_eq!(
        (s.obs_width(), paper.obs_width()),
        (OBS + WIRE_VECTORS, OBS)
    );
    let mut gpu = GpuEnv::new(ctx(), s.clone()).unwrap();
    let mut cpu = CpuEnv::new(s.clone());
    let mut cpu_paper = CpuEnv::new(paper);
    obs_close(
        &s,
        s.scenario_of[7],
        &gpu.observations()[7],
        &cpu.observations()[7],
    )
    .unwrap();
    let mut live = vec![true; n];
    let (mut checked, mut near, mut ties, mut prox) = (0usize, 0usize, 0usize, 0usize);
    for step in 0..300 {
        let actions: Vec<[f32; JOINTS]> = (0..n)
            .map(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.0f32)))
            .collect();
        let before = cpu.scenarios().to_vec();
        let (g, c, p) = (
            gpu.step(&actions),
            cpu.step(&actions),
            cpu_paper.step(&actions),
        );
        for i in compare(&s, &before, &g, &c, &live, step) {
            live[i] = false;
        }
        let state = cpu.observations_f64();
        for i in 0..n {
            assert_eq!(&c.next_obs[i][..OBS], &p.next_obs[i][..], "step {step} {i}");
            assert_eq!(&c.obs[i][..OBS], &p.obs[i][..], "step {step} {i}");
            // The proximity cost: the paper's reward less 3 · (1 − clip(m / 5, 0, 1)).
            if c.kind[i] == RewardKind::None {
                let q: [f64; JOINTS] = std::array::from_fn(|j| c.next_obs[i][j] as f64);
                let sc = &s.scenarios[before[i] as usize];
                let m = link_clearance(
                    &s.reward.robot.joint_points(&q),
                    &sc.wires,
                    s.reward.link_radius,
                    s.reward.safety_margin,
                )
                .min_margin();
                let cost = 3.0 * (1.0 - (m / 5.0).clamp(0.0, 1.0));
                let want = p.reward[i] as f64 - cost;
                assert!(
                    (c.reward[i] as f64 - want).abs() < 1e-3,
                    "step {step} {i}: {} vs {want}",
                    c.reward[i]
                );
                prox += usize::from(cost > 0.0);
            }
            if c.episode[i].is_some() {
                continue;
            }
            // The twin's state after the step, in float64, against the model.
            let q: [f64; JOINTS] = std::array::from_fn(|j| state[i][j]);
            let sc = &s.scenarios[before[i] as usize];
            let pts = s.reward.robot.joint_points(&q);
            let r = &s.reward;
            let want = link_wire_vectors(
                &pts,
                &sc.wires,
                r.link_radius,
                r.safety_margin,
                s.distance_cap,
            );
            for (link, u) in want.iter().enumerate() {
                // Two wires equally near (margins within 1e-6 cm) may be picked either way.
                let mut d: Vec<f64> = sc
                    .wires
                    .iter()
                    .map(|w| {
                        psac::model::segment_distance(
                            pts[link],
                            pts[link + 1],
                            psac::model::v3(w.from),
                            psac::model::v3(w.to),
                        ) - (r.link_radius + w.radius + r.safety_margin)
                    })
                    .collect();
                d.sort_by(f64::total_cmp);
                if d.len() > 1 && d[1] - d[0] < 1e-6 {
                    ties += 1;
                    continue;
                }
                for k in 0..3 {
                    let got = state[i][OBS + 3 * link + k];
                    assert!(
                        (got - u[k]).abs() <= 1e-9 * (1.0 + u.norm()),
                        "step {step} instance {i} link {link}: {got} vs {}",
                        u[k]
                    );
                    let stored = c.next_obs[i][OBS + 3 * link + k];
                    assert!((stored - u[k] as f32).abs() <= 1e-5 * (1.0 + u.norm() as f32));
                }
                checked += 1;
                near += usize::from(u.norm() < 30.0);
            }
        }
    }
    let aside = live.iter().filter(|l| !**l).count();
    eprintln!(
        "{checked} link vectors checked ({near} within 30 cm, {ties} ties); {prox} steps paid \
         the proximity cost; {aside} aside"
    );
    assert!(prox > 1000, "{prox} steps near a wire");
    assert!(
        aside * 100 <= n,
        "{aside} of {n} instances hit a decision boundary"
    );
    assert!(
        checked > 100_000 && near > 1000,
        "{checked} checked, {near} near"
    );
    // A saved paper environment does not fit an extended one: refused, naming the key.
    let saved = VecEnv::save_state(&mut cpu_paper);
    let e = gpu.restore_state(&saved).unwrap_err();
    assert_eq!(e.field, "env.observation");
    let e = cpu.restore_state(&saved).unwrap_err();
    assert_eq!(e.field, "env.observation");
}

#[test]
fn gradient_observation_matches_the_float64_model_on_the_device_and_in_the_twin() {
    // 512 instances over 64 random scenarios (1–3 wires), 300 random steps with resets. The
    // gradient observation's first 48 values are the extended one's (a twin observing that,
    // driven alike, gives them exactly); its margin gradient is the float64 model's
    // `margin_gradient` at the twin's float64 state (to float32 rounding); the kernel's
    // observations agree with the twin's (`obs_close`), resets included.
    use psac::model::margin_gradient;
    let mut rng = rng(17);
    let n = 512;
    let sets = [
        "scenario.count=64",
        "scenario.distribution=random",
        "env.observation=gradient",
    ];
    let s = setup(&sets, n);
    let extended = setup(&[sets[0], sets[1], "env.observation=extended"], n);
    assert_eq!(s.obs_width(), OBS + WIRE_VECTORS + MARGIN_GRADIENT);
    let mut gpu = GpuEnv::new(ctx(), s.clone()).unwrap();
    let mut cpu = CpuEnv::new(s.clone());
    let mut cpu_ext = CpuEnv::new(extended);
    // The first observations (the starts' gradients, uploaded from the host) agree.
    let (g0, c0) = (gpu.observations(), cpu.observations());
    for i in 0..n {
        obs_close(&s, s.scenario_of[i], &g0[i], &c0[i]).unwrap();
    }
    let mut live = vec![true; n];
    let (mut checked, mut near) = (0usize, 0usize);
    for step in 0..300 {
        let actions: Vec<[f32; JOINTS]> = (0..n)
            .map(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.0f32)))
            .collect();
        let before = cpu.scenarios().to_vec();
        let (g, c, e) = (
            gpu.step(&actions),
            cpu.step(&actions),
            cpu_ext.step(&actions),
        );
        for i in compare(&s, &before, &g, &c, &live, step) {
            live[i] = false;
        }
        let state = cpu.observations_f64();
        for i in 0..n {
            let w = OBS + WIRE_VECTORS;
            assert_eq!(&c.next_obs[i][..w], &e.next_obs[i][..], "step {step} {i}");
            assert_eq!(&c.obs[i][..w], &e.obs[i][..], "step {step} {i}");
            if c.episode[i].is_some() {
                continue;
            }
            let q: [f64; JOINTS] = std::array::from_fn(|j| state[i][j]);
            let sc = &s.scenarios[before[i] as usize];
            let r = &s.reward;
            let want = margin_gradient(
                &r.robot.kinematics(&q),
                &sc.wires,
                r.link_radius,
                r.safety_margin,
            );
            let norm = want.iter().map(|x| x * x).sum::<f64>().sqrt();
            for j in 0..JOINTS {
                let got = state[i][w + j];
                assert!(
                    (got - want[j]).abs() <= 1e-9 * (1.0 + norm),
                    "step {step} instance {i} joint {j}: {got} vs {}",
                    want[j]
                );
                let stored = c.next_obs[i][w + j];
                assert!((stored - want[j] as f32).abs() <= 1e-5 * (1.0 + norm as f32));
            }
            checked += 1;
            let m = link_clearance(
                &r.robot.joint_points(&q),
                &sc.wires,
                r.link_radius,
                r.safety_margin,
            )
            .min_margin();
            near += usize::from(m < 10.0 && norm > 1.0);
        }
    }
    let aside = live.iter().filter(|l| !**l).count();
    eprintln!("{checked} gradients checked ({near} within 10 cm of a wire); {aside} aside");
    assert!(
        aside * 50 <= n,
        "{aside} of {n} instances hit a decision boundary"
    );
    assert!(
        checked > 50_000 && near > 1000,
        "{checked} checked, {near} near"
    );
}

/// What a shielded run of random actions gave.
struct Shielded {
    /// Twin steps that ended in a collision.
    collisions: usize,
    /// The same actions' collisions without the shield.
    unshielded: usize,
    /// Twin steps the shield changed.
    corrected: usize,
    /// Instances set aside (ambiguous, or differing).
    aside: usize,
    /// Of them, set aside as ambiguous.
    ambiguous: usize,
}

impl Shielded {
    /// The run tested the shield: it changed over 1000 steps, and at most 1 instance in 20 was
    /// set aside.
    fn assert_exercised(&self) {
        assert!(self.corrected > 1000, "{} steps corrected", self.corrected);
        assert!(
            self.aside * 20 <= 512,
            "{} of 512 instances set aside",
            self.aside
        );
    }
}

type Scenario = psac::problem::scenario::Scenario;

/// `sets` (a shield on) for 512 instances over 64 random scenarios, 300 random steps from
/// `seed`, with resets. The kernel agrees with the twin (`compare`), except that an instance
/// whose step differs where `ambiguous(setup, scenario, q_l, raw step)` says float32 may decide
/// it the other way is set aside from then on; each twin step that did not end an episode is
/// `twin(setup, scenario, q_l, raw step)`; the same actions also go through the env without
/// the shield (`sets` less `shield_sets`, the last ones).
fn shielded_run(
    sets: &[&str],
    shield_sets: usize,
    seed: u64,
    ambiguous: impl Fn(&EnvSetup, &Scenario, &[f64; JOINTS], [f64; JOINTS]) -> bool,
    twin: impl Fn(&EnvSetup, &Scenario, &[f64; JOINTS], [f64; JOINTS]) -> [f64; JOINTS],
) -> Shielded {
    let mut rng = rng(seed);
    let n = 512;
    let s = setup(sets, n);
    let plain = setup(&sets[..sets.len() - shield_sets], n);
    let mut gpu = GpuEnv::new(ctx(), s.clone()).unwrap();
    let mut cpu = CpuEnv::new(s.clone());
    let mut cpu_plain = CpuEnv::new(plain);
    let mut live = vec![true; n];
    let mut out = Shielded {
        collisions: 0,
        unshielded: 0,
        corrected: 0,
        aside: 0,
        ambiguous: 0,
    };
    let raw = |a: &[f32; JOINTS]| std::array::from_fn(|j| s.step_size * a[j] as f64);
    for step in 0..300 {
        let actions: Vec<[f32; JOINTS]> = (0..n)
            .map(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.0f32)))
            .collect();
        let before = cpu.scenarios().to_vec();
        let state = cpu.observations_f64().clone();
        let q_l = |i: usize| -> [f64; JOINTS] { std::array::from_fn(|j| state[i][j]) };
        let (g, c, p) = (
            gpu.step(&actions),
            cpu.step(&actions),
            cpu_plain.step(&actions),
        );
        for i in 0..n {
            let next = c.episode[i].map_or(before[i], |_| s.next_scenario(before[i]));
            let differs = g.kind[i] != c.kind[i]
                || obs_close(&s, before[i], &g.next_obs[i], &c.next_obs[i]).is_err()
                || obs_close(&s, next, &g.obs[i], &c.obs[i]).is_err();
            let sc = &s.scenarios[before[i] as usize];
            if live[i] && differs && ambiguous(&s, sc, &q_l(i), raw(&actions[i])) {
                live[i] = false;
                out.ambiguous += 1;
            }
        }
        for i in compare(&s, &before, &g, &c, &live, step) {
            live[i] = false;
        }
        let after = cpu.observations_f64();
        for i in (0..n).filter(|&i| c.episode[i].is_none()) {
            let sc = &s.scenarios[before[i] as usize];
            let (from, a) = (q_l(i), raw(&actions[i]));
            let dq = twin(&s, sc, &from, a);
            for j in 0..JOINTS {
                assert!(
                    (after[i][j] - (from[j] + dq[j])).abs() < 1e-12,
                    "step {step} {i}"
                );
            }
            out.corrected += usize::from(dq.iter().zip(&a).any(|(d, a)| (d - a).abs() > 1e-9));
        }
        let collided = |b: &StepBatch| {
            b.kind
                .iter()
                .filter(|k| **k == RewardKind::Collision)
                .count()
        };
        out.collisions += collided(&c);
        out.unshielded += collided(&p);
    }
    out.aside = live.iter().filter(|l| !**l).count();
    eprintln!(
        "collisions: {} shielded, {} not; {} steps corrected; {} aside ({} ambiguous)",
        out.collisions, out.unshielded, out.corrected, out.aside, out.ambiguous
    );
    out
}

#[test]
fn shielded_env_matches_the_cpu_twin_and_collides_less() {
    // env.shield_margin = 1 cm (the tightest pair): an instance is ambiguous when its tightest
    // pair was (`gradient_ambiguous`: float32 may pick the other pair, so another correction);
    // the twin's step is the float64 model's shield on the clipped action; the same random
    // actions without the shield collide several times as often.
    use psac::model::{shield, tightest_margin};
    let sets = [
        "scenario.count=64",
        "scenario.distribution=random",
        "env.observation=gradient",
        "env.shield_margin=1",
    ];
    // The float32 state drifts ~1e-5 rad from the twin's, ~1e-3 cm of margin.
    let ambiguous =
        |s: &EnvSetup, sc: &Scenario, q: &[f64; JOINTS], _| gradient_ambiguous(s, sc, q, 3e-3);
    let twin = |s: &EnvSetup, sc: &Scenario, q_l: &[f64; JOINTS], dq| {
        let r = &s.reward;
        let kin = r.robot.kinematics(q_l);
        let (m, grad) = tightest_margin(&kin, &sc.wires, r.link_radius, r.safety_margin);
        shield(m, &grad, dq, 1.0, s.step_size)
    };
    let r = shielded_run(&sets, 1, 19, ambiguous, twin);
    r.assert_exercised();
    assert!(
        r.unshielded > 200 && r.collisions * 4 < r.unshielded,
        "{} collisions shielded vs {}",
        r.collisions,
        r.unshielded
    );
}

#[test]
fn the_all_pairs_shield_matches_the_cpu_twin_and_never_collides() {
    // env.shield = "all", 1 cm, its corrections charged (reward.shield_penalty = 2): an
    // instance is ambiguous where the float64 shield itself changes under a 3e-3 cm shift of
    // every margin (a projection or a halving decided at its threshold, which float32 may
    // decide the other way); the twin's step is the float64 `shield_all`; no twin step ends in
    // a collision (the shield checks the step's end).
    let sets = [
        "scenario.count=64",
        "scenario.distribution=random",
        "env.observation=gradient",
        "env.shield_margin=1",
        "env.shield=all",
        "reward.shield_penalty=2",
    ];
    let at = |s: &EnvSetup, sc: &Scenario, q_l: &[f64; JOINTS], dq, safety: f64| {
        let r = psac::model::RewardParams {
            safety_margin: safety,
            ..s.reward.clone()
        };
        psac::model::shield_all(&r, q_l, &sc.wires, dq, 1.0, s.step_size)
    };
    let twin = |s: &EnvSetup, sc: &Scenario, q_l: &[f64; JOINTS], dq| {
        at(s, sc, q_l, dq, s.reward.safety_margin)
    };
    let ambiguous = |s: &EnvSetup, sc: &Scenario, q_l: &[f64; JOINTS], dq| {
        let m = s.reward.safety_margin;
        let nominal = at(s, sc, q_l, dq, m);
        [m - 3e-3, m + 3e-3].iter().any(|&shifted| {
            let o = at(s, sc, q_l, dq, shifted);
            o.iter().zip(&nominal).any(|(a, b)| (a - b).abs() > 1e-6)
        })
    };
    let r = shielded_run(&sets, 3, 23, ambiguous, twin);
    r.assert_exercised();
    assert_eq!(r.collisions, 0, "no shielded step ends in a wire");
    assert!(r.unshielded > 200, "{} collisions unshielded", r.unshielded);
}
