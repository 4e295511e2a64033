//! `sextic_fitness` kernel vs the float64 model (src/model/fitness.rs, `evaluate_fitness`).
//! The reference gets the f32-rounded inputs. Tolerances: f, ΣΔθ, ΔL to 1e-4 relative, Δθ_i to
//! 1e-4 relative or 1e-4 rad, min clearance to 2e-3 cm; `f_ob` identical except where the
//! clearance is within 1e-3 cm of the threshold (then f is not compared).

use kernels_tests::{assert_no_mismatch, close, ctx, rng, SIZES};
use psac::kernels::sextic_fitness::{ScenarioSet, SexticFitnessKernel};
use psac::model::DIMS;
use psac::model::{evaluate_fitness, FitnessParams, Wire};
use psac::Config;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

fn f32_rounded(p: &FitnessParams) -> FitnessParams {
    let r = |x: f64| x as f32 as f64;
    let mut p = p.clone();
    p.start = p.start.map(r);
    p.goal = p.goal.map(r);
    p.end_derivatives = p.end_derivatives.map(|d| d.map(r));
    p.wires = p
        .wires
        .iter()
        .map(|w| Wire {
            from: w.from.map(r),
            to: w.to.map(r),
            radius: w.radius,
        })
        .collect();
    p
}

/// Runs the kernel and compares; returns (collision-free, colliding) counts.
fn check(scenarios: &[FitnessParams], x: &[[f32; DIMS]], scenario_of: &[u32]) -> (usize, usize) {
    let set = ScenarioSet::new(scenarios).unwrap();
    let out = SexticFitnessKernel::new(ctx())
        .run(ctx(), &set, x, scenario_of)
        .unwrap();
    assert_eq!(out.len(), x.len());
    let refs: Vec<FitnessParams> = scenarios.iter().map(f32_rounded).collect();
    let results: Vec<Result<u32, String>> = x
        .par_iter()
        .zip(scenario_of)
        .zip(&out)
        .enumerate()
        .map(|(i, ((xi, &s), got))| {
            let want = evaluate_fitness(&refs[s as usize], &xi.map(|v| v as f64));
            let g = got.result();
            let msg = |what: &str, a: f32, b: f64| {
                Err(format!(
                    "particle {i} (scenario {s}, x {xi:?}): {what} {a} vs {b}"
                ))
            };
            if g.f_ob > 1 {
                return Err(format!("particle {i}: f_ob unwritten ({:#x})", g.f_ob));
            }
            let c = want.min_clearance;
            if c.is_infinite() {
                if !g.min_clearance.is_infinite() {
                    return msg("min clearance", g.min_clearance, c);
                }
            } else if !close(g.min_clearance, c, 2e-3, 0.0) {
                return msg("min clearance", g.min_clearance, c);
            }
            if g.f_ob != want.f_ob {
                return if c.abs() < 1e-3 {
                    Ok(want.f_ob)
                } else {
                    msg("f_ob", g.f_ob as f32, want.f_ob as f64)
                };
            }
            for j in 0..6 {
                if !close(g.dtheta[j], want.dtheta[j], 1e-4, 1e-4) {
                    return msg(&format!("dtheta[{j}]"), g.dtheta[j], want.dtheta[j]);
                }
            }
            if !close(g.sum_dtheta, want.sum_dtheta, 0.0, 1e-4) {
                return msg("sum_dtheta", g.sum_dtheta, want.sum_dtheta);
            }
            if !close(g.path_length, want.path_length, 1e-4, 1e-4) {
                return msg("dL", g.path_length, want.path_length);
            }
            if !close(g.f, want.f, 1e-7, 1e-4) {
                return msg("f", g.f, want.f);
            }
            Ok(want.f_ob)
        })
        .collect();
    let bad: Vec<&String> = results.iter().filter_map(|r| r.as_ref().err()).collect();
    assert_no_mismatch(&bad);
    let free = results.iter().filter(|r| matches!(r, Ok(1))).count();
    (free, results.len() - free)
}

fn paper() -> FitnessParams {
    Config::load(None, &[]).unwrap().fitness_params()
}

fn random_x(rng: &mut ChaCha8Rng, a6: f32) -> [f32; DIMS] {
    let mut x: [f32; DIMS] = std::array::from_fn(|_| rng.random_range(-a6..a6));
    x[6] = rng.random_range(2.0..5.0);
    x
}

#[test]
fn sextic_fitness_should_match_reference_on_hard_cases() {
    let p = paper();
    let mut open = p.clone();
    open.wires.clear();
    let mut moving = p.clone();
    moving.end_derivatives = [[0.3, -0.2, 0.1, 0.4]; 6];
    let mut graded = p.clone();
    graded.penalty = 0.05;
    let xs = vec![
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 3.0], // straight path: collides
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0], // straight path, other T
        [
            -0.0010819803,
            0.0025683486,
            0.000297299,
            -0.00128957,
            0.0015327506,
            0.001922562,
            5.0,
        ], // free
        [0.0128, -0.0128, 0.0128, -0.0128, 0.0128, -0.0128, 5.0], // the box's corner
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1e-3], // tiny T
    ];
    let scenarios = vec![p, open, moving];
    let mut x = Vec::new();
    let mut idx = Vec::new();
    for s in 0..scenarios.len() as u32 {
        for xi in &xs {
            x.push(*xi);
            idx.push(s);
        }
    }
    let (free, hit) = check(&scenarios, &x, &idx);
    assert!(free >= 5 && hit >= 2, "{free} free, {hit} colliding");
    // The graded penalty is shared by a launch: its own set.
    check(&[graded], &xs, &[0; 5]);
}

#[test]
fn sextic_fitness_should_match_reference_at_every_size() {
    let mut rng = rng(4);
    let p = paper();
    for n in SIZES {
        let x: Vec<[f32; DIMS]> = (0..n).map(|_| random_x(&mut rng, 0.0128)).collect();
        let (free, hit) = check(std::slice::from_ref(&p), &x, &vec![0; n]);
        if n >= 1000 {
            assert!(free > 0 && hit > 0, "n = {n}: {free} free, {hit} colliding");
        }
    }
}

#[test]
fn sextic_fitness_many_scenarios_in_one_dispatch() {
    // 200 scenarios with their own starts, goals, end derivatives and 0–3 wires, particles
    // interleaved across them.
    let mut rng = rng(5);
    let base = paper();
    let scenarios: Vec<FitnessParams> = (0..200)
        .map(|k| {
            let mut p = base.clone();
            p.start = std::array::from_fn(|_| rng.random_range(-3.0..3.0));
            p.goal = std::array::from_fn(|_| rng.random_range(-3.0..3.0));
            if k % 3 == 0 {
                p.end_derivatives =
                    std::array::from_fn(|_| std::array::from_fn(|_| rng.random_range(-0.5..0.5)));
            }
            p.wires = (0..k % 4)
                .map(|_| {
                    let mut pt = || std::array::from_fn(|_| rng.random_range(-80.0..80.0));
                    Wire {
                        from: pt(),
                        to: pt(),
                        radius: rng.random_range(0.5..4.0),
                    }
                })
                .collect();
            p
        })
        .collect();
    let n = 20_011;
    let x: Vec<[f32; DIMS]> = (0..n).map(|_| random_x(&mut rng, 0.02)).collect();
    let idx: Vec<u32> = (0..n).map(|_| rng.random_range(0..200)).collect();
    let (free, hit) = check(&scenarios, &x, &idx);
    assert!(free > 0 && hit > 0, "{free} free, {hit} colliding");
}

#[test]
fn bad_scenario_index_is_an_error() {
    let set = ScenarioSet::new(&[paper()]).unwrap();
    let e = SexticFitnessKernel::new(ctx())
        .run(ctx(), &set, &[[0.0; DIMS]], &[3])
        .unwrap_err();
    assert!(e.contains("scenario 3 of 1"), "{e}");
}
