//! The vectorised CPU engine (`psac::simd`) against the float64 model, on every instruction
//! set this CPU runs (the portable build always among them), on fresh random inputs and the
//! hard cases: parallel, collinear and zero-length segments, singular poses, lane tails
//! (batch sizes 1, 15, 16, 17 and large), plans that collide in one lane only.
//!
//! Tolerances (float32 against float64, lengths in cm on an arm of ~100 cm): joint points
//! 1e-4 cm; segment distances 2e-4 cm; fitness 1e-4 relative, clearance 1e-3 cm, f_ob equal
//! except within 1e-3 cm of a threshold; one env step: observations 1e-3, rewards 1e-3 + 1e-5
//! relative, reward kinds equal except within 1e-3 cm (or rad) of a threshold. Between
//! instruction sets every result is bit for bit the same.

mod common;

use psac::config::Config;
use psac::env::simd::SimdEnv;
use psac::env::{cpu::CpuEnv, EnvSetup, StepBatch, VecEnv};
use psac::model::{
    evaluate_fitness, link_clearance, segment_distance, step_reward, FitnessParams, RewardKind,
    Robot, DIMS, JOINTS, V3,
};
use psac::problem::Problem;
use psac::pso::SwarmProblem;
use psac::simd::fitness::FitnessOut;
use psac::simd::geometry::segment_distances;
use psac::simd::{DhLanes, FitnessBatch, FitnessScenario, FkBatch, Isa, F, LANES};
use rand::Rng;
use std::f64::consts::PI;

fn config(sets: &[&str]) -> Config {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Config::load(None, &sets).unwrap()
}

#[test]
fn every_instruction_set_is_tested_here() {
    let isas = Isa::available();
    eprintln!("instruction sets: {isas:?}");
    assert_eq!(isas.last(), Some(&Isa::Portable));
    assert!(isas.contains(&Isa::detect()));
}

#[test]
fn sin_cos_is_within_two_ulps_of_float64() {
    let mut rng = common::seeded("sin_cos");
    let mut worst = 0.0f64;
    for round in 0..2000 {
        let x = F(std::array::from_fn(|l| match (round, l) {
            (0, l) => (l as f32 - 8.0) * std::f32::consts::FRAC_PI_4,
            _ => rng.random_range(-20.0..20.0f32),
        }));
        let (s, c) = x.sin_cos();
        for l in 0..LANES {
            let (rs, rc) = (x.0[l] as f64).sin_cos();
            worst = worst
                .max((s.0[l] as f64 - rs).abs())
                .max((c.0[l] as f64 - rc).abs());
        }
    }
    assert!(worst < 2.5e-7, "worst |error| {worst}");
}

/// Random configurations plus the singular ones (all zero, wrist aligned, elbow stretched,
/// ±π and ±2π on every joint).
fn configurations(n: usize, rng: &mut impl Rng) -> Vec<[f32; JOINTS]> {
    let special: Vec<[f32; JOINTS]> = vec![
        [0.0; JOINTS],
        [0.3, -1.2, 2.0, 0.7, 0.0, 3.0],
        [0.0, 0.0, std::f32::consts::FRAC_PI_2, 0.0, 0.0, 0.0],
        [std::f32::consts::PI; JOINTS],
        [-std::f32::consts::PI; JOINTS],
        [std::f32::consts::TAU; JOINTS],
        [-std::f32::consts::TAU; JOINTS],
    ];
    (0..n)
        .map(|i| {
            special.get(i).copied().unwrap_or_else(|| {
                std::array::from_fn(|_| rng.random_range(-2.0 * PI..2.0 * PI) as f32)
            })
        })
        .collect()
}

/// The joint points of `q` on every instruction set against `robot`'s float64 kinematics
/// (1e-4 cm), and bit-equal across instruction sets.
fn check_fk(robot: &Robot, q: &[[f32; JOINTS]]) {
    let dh = DhLanes::new(robot);
    let mut first: Option<FkBatch> = None;
    for isa in Isa::available() {
        let mut batch = FkBatch::pack(q);
        psac::simd::fk::fk(isa, &dh, &mut batch);
        for (i, q) in q.iter().enumerate() {
            let want = robot.joint_points(&q.map(|x| x as f64));
            let got = batch.points_of(i);
            for k in 0..=JOINTS {
                for c in 0..3 {
                    let e = (got[k][c] as f64 - want[k][c]).abs();
                    assert!(
                        e < 1e-4,
                        "{isa:?} n {} item {i} p{k}[{c}]: {} vs {} (q {q:?})",
                        q.len(),
                        got[k][c],
                        want[k][c]
                    );
                }
            }
        }
        match &first {
            None => first = Some(batch),
            Some(f) => {
                for i in 0..q.len() {
                    assert_eq!(f.points_of(i), batch.points_of(i), "{isa:?} item {i}");
                }
            }
        }
    }
}

#[test]
fn kinematics_match_the_float64_model_on_every_isa_and_batch_size() {
    let mut rng = common::seeded("simd_fk");
    let robot = Robot::puma560();
    for n in [1, LANES - 1, LANES, LANES + 1, 1000, 100_003] {
        check_fk(&robot, &configurations(n, &mut rng));
    }
}

#[test]
fn another_dh_table_with_offsets_matches_too() {
    // A UR5e-like table (cm) with joint offsets: every row moves, no zero-length link.
    let mut robot = Robot::puma560();
    let rows = [
        (PI / 2.0, 16.25, 0.0, 0.1),
        (0.0, 0.0, -42.5, -0.2),
        (0.0, 0.0, -39.22, 0.0),
        (PI / 2.0, 13.33, 0.0, 0.3),
        (-PI / 2.0, 9.97, 0.0, 0.0),
        (0.0, 9.96, 0.0, -0.4),
    ];
    for (r, (alpha, d, a, offset)) in robot.dh.iter_mut().zip(rows) {
        (r.alpha, r.d, r.a, r.offset) = (alpha, d, a, offset);
    }
    let mut rng = common::seeded("simd_fk_ur");
    check_fk(&robot, &configurations(333, &mut rng));
}

fn v(p: [f32; 3]) -> V3<f64> {
    V3::new(p[0] as f64, p[1] as f64, p[2] as f64)
}

#[test]
fn segment_distances_match_the_float64_model_including_degenerate_pairs() {
    let mut rng = common::seeded("simd_segdist");
    let mut pairs: Vec<[[f32; 3]; 4]> = vec![
        // Parallel overlapping, anti-parallel, parallel disjoint.
        [[0., 0., 0.], [10., 0., 0.], [2., 3., 4.], [12., 3., 4.]],
        [[0., 0., 0.], [10., 0., 0.], [12., 3., 4.], [2., 3., 4.]],
        [[0., 0., 0.], [10., 0., 0.], [15., 3., 0.], [25., 3., 0.]],
        // Collinear overlapping and disjoint.
        [[0., 0., 0.], [10., 0., 0.], [5., 0., 0.], [15., 0., 0.]],
        [[0., 0., 0.], [10., 0., 0.], [20., 0., 0.], [13., 0., 0.]],
        // Zero-length: point–segment (foot inside, beyond the end), point–point, both ways.
        [[5., 4., 0.], [5., 4., 0.], [0., 0., 0.], [10., 0., 0.]],
        [[13., 4., 0.], [13., 4., 0.], [0., 0., 0.], [10., 0., 0.]],
        [[1., 2., 3.], [1., 2., 3.], [4., 6., 3.], [4., 6., 3.]],
        [[0., 0., 0.], [10., 0., 0.], [5., 4., 0.], [5., 4., 0.]],
        // Crossing, skew with interior closest points, T shape.
        [[-1., 0., 0.], [1., 0., 0.], [0., -1., 0.], [0., 1., 0.]],
        [[-1., 0., 0.], [1., 0., 0.], [0., -1., 2.5], [0., 1., 2.5]],
        [[0., 0., 0.], [1., 0., 0.], [3., -1., 0.], [3., 1., 0.]],
        // Nearly parallel, long (the paper's wire against a link).
        [
            [-50., 0., 10.],
            [50., 0.001, 10.],
            [-100., 30., 10.],
            [100., 30., 10.],
        ],
        [
            [-50., 29., 10.],
            [50., 29.0001, 10.2],
            [-100., 30., 10.],
            [100., 30., 10.],
        ],
    ];
    while pairs.len() < 5003 {
        let mut p = || std::array::from_fn(|_| rng.random_range(-100.0..100.0f32));
        let (a, b, c) = (p(), p(), p());
        let d = if pairs.len().is_multiple_of(7) {
            // Parallel to the first segment, scaled.
            std::array::from_fn(|k| c[k] + 0.7 * (b[k] - a[k]))
        } else {
            p()
        };
        pairs.push([a, b, c, d]);
    }
    let mut first: Option<Vec<f32>> = None;
    for isa in Isa::available() {
        for n in [1, LANES - 1, LANES + 1, pairs.len()] {
            let got = segment_distances(isa, &pairs[..n]);
            for (i, p) in pairs[..n].iter().enumerate() {
                let want = segment_distance(v(p[0]), v(p[1]), v(p[2]), v(p[3]));
                let e = (got[i] as f64 - want).abs();
                assert!(
                    e < 2e-4 * (1.0 + want),
                    "{isa:?} pair {i} {p:?}: {} vs {want}",
                    got[i]
                );
            }
        }
        let all = segment_distances(isa, &pairs);
        match &first {
            None => first = Some(all),
            Some(f) => assert!(f.iter().zip(&all).all(|(a, b)| a.to_bits() == b.to_bits())),
        }
    }
}

/// The fitness scenarios of a config (the swarm's own, with the clearance guard).
fn scenarios(sets: &[&str]) -> Vec<FitnessParams> {
    let c = config(sets);
    SwarmProblem::of(&c, &Problem::resolve(&c).unwrap()).swarm_params
}

fn particles(params: &[FitnessParams], pop: usize, rng: &mut impl Rng) -> Vec<[f32; DIMS]> {
    let c = Config::default();
    let t = &c.trajectory;
    (0..params.len() * pop)
        .map(|i| {
            std::array::from_fn(|d| {
                if d == JOINTS {
                    rng.random_range(t.duration_min..t.duration_max) as f32
                } else if i.is_multiple_of(5) {
                    0.0 // the straight blend
                } else {
                    rng.random_range(t.a6_min..t.a6_max) as f32
                }
            })
        })
        .collect()
}

fn check_fitness(params: &[FitnessParams], pop: usize, x: &[[f32; DIMS]]) {
    let fast: Vec<FitnessScenario> = params.iter().map(FitnessScenario::new).collect();
    let batch = FitnessBatch {
        scenarios: &fast,
        population: pop,
    };
    let mut first: Option<Vec<FitnessOut>> = None;
    for isa in Isa::available() {
        let all = batch.results(isa, x);
        let mut f = vec![f32::NAN; x.len()];
        batch.evaluate(isa, x, &mut f);
        for (i, (r, x)) in all.iter().zip(x).enumerate() {
            let p = &params[i / pop];
            let want = evaluate_fitness(p, &x.map(|v| v as f64));
            let rel = |a: f32, b: f64| (a as f64 - b).abs() / b.abs().max(1e-6);
            let near_threshold = want.min_clearance.abs() < 1e-3;
            if !near_threshold {
                assert_eq!(r.f_ob, want.f_ob, "{isa:?} particle {i}: f_ob ({want:?})");
                assert!(
                    rel(r.f, want.f) < 1e-4,
                    "{isa:?} {i}: f {} vs {}",
                    r.f,
                    want.f
                );
            }
            assert!(
                rel(r.sum_dtheta, want.sum_dtheta) < 1e-4,
                "{isa:?} {i}: Σ Δθ"
            );
            assert!(
                rel(r.path_length, want.path_length) < 1e-4,
                "{isa:?} {i}: ΔL"
            );
            if want.min_clearance.is_finite() {
                let e = (r.min_clearance as f64 - want.min_clearance).abs();
                assert!(
                    e < 1e-3,
                    "{isa:?} {i}: clearance {} vs {}",
                    r.min_clearance,
                    want.min_clearance
                );
            } else {
                assert_eq!(r.min_clearance, f32::INFINITY);
            }
            // Stopping at the first colliding block changes nothing in f.
            assert_eq!(f[i].to_bits(), r.f.to_bits(), "{isa:?} {i}: early exit");
        }
        match &first {
            None => first = Some(all),
            Some(fst) => assert_eq!(fst, &all, "{isa:?} against the first instruction set"),
        }
    }
}

#[test]
fn fitness_matches_the_float64_model_on_the_paper_scenario() {
    let mut rng = common::seeded("simd_fitness_paper");
    for k in [64, 2, 16, 17, 33] {
        let s = format!("pso.samples={k}");
        let params = scenarios(&[&s]);
        for pop in [1, LANES - 1, LANES + 1, 200] {
            let x = particles(&params, pop, &mut rng);
            check_fitness(&params, pop, &x);
        }
    }
}

#[test]
fn fitness_matches_on_random_scenarios_with_the_penalty_and_without_wires() {
    let mut rng = common::seeded("simd_fitness_random");
    let seed = format!("scenario.random.seed={}", rng.random::<u32>());
    let params = scenarios(&[
        "scenario.count=12",
        "scenario.distribution=random",
        "scenario.random.wires_max=5",
        &seed,
    ]);
    let x = particles(&params, 37, &mut rng);
    check_fitness(&params, 37, &x);
    let penalised = scenarios(&["pso.penalty=3.0"]);
    check_fitness(&penalised, 101, &particles(&penalised, 101, &mut rng));
    let open = scenarios(&["scenario.wires=[]"]);
    check_fitness(&open, 20, &particles(&open, 20, &mut rng));
}

/// Steps both envs from the same states with the same actions, many times, and compares each
/// step's results.
fn check_env(sets: &[&str], n: usize, rounds: usize) {
    let c = config(sets);
    let problem = Problem::resolve(&c).unwrap();
    let setup = EnvSetup::new(&c, &problem, n);
    let mut rng = common::seeded(&format!("simd_env_{n}_{}", sets.join(",")));
    let mut driver = CpuEnv::new(setup.clone());
    let mut guide_only = setup.reward.clone();
    guide_only.terms.reward_no_progress = 0.0;
    guide_only.terms.proximity_penalty = 0.0;
    let mut first: Option<Vec<StepBatch>> = None;
    let mut states = Vec::new();
    let mut actions = Vec::new();
    for _ in 0..rounds {
        let a: Vec<[f32; JOINTS]> = (0..n)
            .map(|_| std::array::from_fn(|_| rng.random_range(-1.3..1.3f32)))
            .collect();
        states.push(driver.observations_f64().clone());
        driver.step(&a);
        actions.push(a);
    }
    for isa in Isa::available() {
        let mut reference = CpuEnv::new(setup.clone());
        let mut fast = SimdEnv::on(setup.clone(), isa).unwrap();
        let mut out = StepBatch::empty(setup.obs_width());
        let mut batches = Vec::new();
        for (state, a) in states.iter().zip(&actions) {
            for i in 0..n {
                reference.start_from(i, &state[i]).unwrap();
                fast.start_from(i, &state[i]).unwrap();
            }
            let want = reference.step(a);
            // Poisoned outputs: every element must be written.
            out.next_obs.as_flat_mut().fill(f32::NAN);
            out.obs.as_flat_mut().fill(f32::NAN);
            out.reward.fill(f32::NAN);
            fast.step_into(a, &mut out);
            for i in 0..n {
                let q: [f64; JOINTS] = std::array::from_fn(|j| want.next_obs[i][j] as f64);
                let sc = &setup.scenarios[reference.scenarios()[i] as usize];
                let cl = link_clearance(
                    &setup.reward.robot.joint_points(&q),
                    &sc.wires,
                    setup.reward.link_radius,
                    setup.reward.safety_margin,
                );
                let goal_err = (0..JOINTS)
                    .map(|j| (q[j] - sc.goal[j]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                // r_q alone (no r⁻, no proximity cost): within rounding of 0 the step sits on
                // R_o's no-progress threshold, where float32 may land on either side.
                let q_l: [f64; JOINTS] = std::array::from_fn(|j| state[i][j]);
                let r_q = step_reward(&guide_only, &q_l, &q, &sc.goal, &sc.wires);
                let near = cl.min_margin().abs() < 1e-3
                    || (goal_err - setup.reward.success_tolerance).abs() < 1e-4
                    || (r_q.kind == RewardKind::None && r_q.reward.abs() < 1e-4);
                if !near {
                    assert_eq!(out.kind[i], want.kind[i], "{isa:?} instance {i}");
                    let e = (out.reward[i] - want.reward[i]).abs();
                    assert!(
                        e < 1e-3 + 1e-5 * want.reward[i].abs(),
                        "{isa:?} instance {i}: reward {} vs {}",
                        out.reward[i],
                        want.reward[i]
                    );
                    assert_eq!(out.terminated[i], want.terminated[i]);
                    assert_eq!(out.truncated[i], want.truncated[i]);
                    assert_eq!(out.episode[i].is_some(), want.episode[i].is_some());
                    for (f, (a, b)) in out.next_obs[i].iter().zip(&want.next_obs[i]).enumerate() {
                        assert!(
                            (a - b).abs() < 1e-3,
                            "{isa:?} instance {i} next_obs[{f}]: {a} vs {b}"
                        );
                    }
                    for (f, (a, b)) in out.obs[i].iter().zip(&want.obs[i]).enumerate() {
                        assert!(
                            (a - b).abs() < 1e-3,
                            "{isa:?} instance {i} obs[{f}]: {a} vs {b}"
                        );
                    }
                }
            }
            batches.push(out.clone());
        }
        match &first {
            None => first = Some(batches),
            Some(f) => {
                for (a, b) in f.iter().zip(&batches) {
                    let bits = |r: &psac::env::Rows<f32>| -> Vec<u32> {
                        r.as_flat().iter().map(|x| x.to_bits()).collect()
                    };
                    assert_eq!(bits(&a.next_obs), bits(&b.next_obs), "{isa:?}");
                    assert_eq!(bits(&a.obs), bits(&b.obs), "{isa:?}");
                    assert_eq!(a.kind, b.kind, "{isa:?}");
                }
            }
        }
    }
}

#[test]
fn env_step_matches_the_float64_env_on_the_paper_scenario() {
    for n in [1, LANES - 1, LANES + 1, 300] {
        check_env(&[], n, 40);
    }
}

#[test]
fn env_step_matches_with_random_scenarios_extended_observation_and_proximity_cost() {
    check_env(
        &[
            "scenario.count=7",
            "scenario.distribution=random",
            "scenario.random.wires_max=4",
            "env.observation=extended",
            "reward.proximity_penalty=0.5",
            "env.start_noise=0.05",
        ],
        53,
        30,
    );
    check_env(&["scenario.wires=[]"], 17, 20);
}

#[test]
fn env_episodes_reset_in_the_same_step_as_the_float64_env() {
    // Whole episodes from the start: kinds and episode ends agree step by step while the
    // trajectories stay apart by float32 rounding only (small actions, away from thresholds).
    let c = config(&[
        "env.max_episode_steps=25",
        "scenario.count=3",
        "scenario.distribution=random",
    ]);
    let problem = Problem::resolve(&c).unwrap();
    let n = 37;
    let setup = EnvSetup::new(&c, &problem, n);
    let mut reference = CpuEnv::new(setup.clone());
    let mut fast = SimdEnv::new(setup).unwrap();
    let mut ends = 0;
    for step in 0..60 {
        let a: Vec<[f32; JOINTS]> = (0..n)
            .map(|i| std::array::from_fn(|j| (((i * 7 + j * 3 + step) % 11) as f32 - 5.0) / 50.0))
            .collect();
        let (want, got) = (reference.step(&a), fast.step(&a));
        assert_eq!(got.truncated, want.truncated, "step {step}");
        assert_eq!(got.terminated, want.terminated, "step {step}");
        for i in 0..n {
            if let (Some(g), Some(w)) = (got.episode[i], want.episode[i]) {
                assert_eq!((g.length, g.outcome), (w.length, w.outcome));
                assert!((g.ret - w.ret).abs() < 1e-2, "{} vs {}", g.ret, w.ret);
                ends += 1;
            }
            for (a, b) in got.obs[i].iter().zip(&want.obs[i]) {
                assert!((a - b).abs() < 1e-3, "step {step} instance {i}: {a} vs {b}");
            }
        }
        assert!(got.kind.iter().zip(&want.kind).all(|(a, b)| a == b));
    }
    assert!(ends >= n, "every instance finished an episode ({ends})");
}

#[test]
fn env_state_round_trips_and_the_shield_is_refused_by_name() {
    let c = config(&[]);
    let problem = Problem::resolve(&c).unwrap();
    let setup = EnvSetup::new(&c, &problem, 19);
    let mut a = SimdEnv::new(setup.clone()).unwrap();
    let acts: Vec<[f32; JOINTS]> = (0..19).map(|i| [0.1 * (i % 3) as f32; JOINTS]).collect();
    for _ in 0..5 {
        a.step(&acts);
    }
    let state = a.save_state();
    let mut b = SimdEnv::new(setup.clone()).unwrap();
    b.restore_state(&state).unwrap();
    let (x, y) = (a.step(&acts), b.step(&acts));
    assert_eq!(x.next_obs.as_flat(), y.next_obs.as_flat());
    assert_eq!(x.reward, y.reward);
    let shielded = config(&["env.shield_margin=1.0"]);
    let s = EnvSetup::new(&shielded, &Problem::resolve(&shielded).unwrap(), 4);
    let e = SimdEnv::new(s)
        .err()
        .expect("the shield is not in the vectorised env");
    assert!(e.to_string().contains("env.shield_margin"), "{e}");
}
