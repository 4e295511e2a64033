//! The device swarm (`shaders/pso.wgsl` + `sextic_fitness`) vs its CPU twin
//! (`psac::pso::cpu::CpuSwarms`, rayon over the float32 model) from the same seed, plus the
//! swarm invariants (bounds, monotone bests) and a full run on the paper scenario checked in
//! the float64 model. Tolerances: initial positions 1e-6 relative (the same float32 formula;
//! only FMA contraction may differ); after a few iterations positions to 1e-4 of each range and
//! swarm bests to 1e-4 relative (fitness agrees to ~1e-6, so early decisions coincide).

use kernels_tests::{ctx, rng};
use psac::config::Config;
use psac::model::evaluate_fitness;
use psac::pso::gpu::GpuSwarms;
use psac::pso::{cpu::CpuSwarms, optimise, PsoSpec, SwarmProblem, Swarms};
use rand::Rng;

fn setup(sets: &[&str], seed: u64) -> (PsoSpec, Vec<psac::model::FitnessParams>) {
    let mut sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    sets.push(format!("run.seed={seed}"));
    let c = Config::load(None, &sets).unwrap();
    let p = SwarmProblem::of(&c, &psac::problem::Problem::resolve(&c).unwrap());
    (p.spec, p.swarm_params)
}

fn assert_close_positions(spec: &PsoSpec, a: &[[f32; 7]], b: &[[f32; 7]], tol: f32) {
    assert_eq!(a.len(), b.len());
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        for d in 0..7 {
            let range = spec.hi[d] - spec.lo[d];
            assert!(
                (x[d] - y[d]).abs() <= tol * range,
                "particle {i} dim {d}: {} vs {}",
                x[d],
                y[d]
            );
        }
    }
}

#[test]
fn device_swarm_matches_cpu_twin_from_the_same_seed() {
    let seed = rng(7).random::<u32>() as u64;
    let (spec, params) = setup(
        &[
            "scenario.count=6",
            "scenario.distribution=random",
            "pso.population=64",
        ],
        seed,
    );
    let pop = spec.population;
    let mut gpu = GpuSwarms::new(ctx(), &spec, &params).unwrap();
    let mut cpu = CpuSwarms::new(&spec, params.clone());
    gpu.init();
    cpu.init();
    assert_close_positions(&spec, &gpu.positions(), &cpu.positions(), 1e-6);
    // Step both one iteration at a time and compare everything. float32 rounding differs
    // between the two (FMA contraction on the device), so a swarm may part ways where a
    // decision sits within rounding: a particle at the (guarded) clearance threshold (the two
    // evaluations disagree on f_ob), a new fitness equal to the personal best within rounding
    // (one side updates the personal best, the other not), or two particles tied for the
    // swarm's best (another leader). Each such swarm is checked to be one of these and set
    // aside from then on; the rest must agree to 1e-4 of each range.
    let mut live = vec![true; params.len()];
    let (mut gp_prev, mut cp_prev) = (gpu.personal_best_f(), cpu.personal_best_f());
    for iteration in 0..=3 {
        if iteration > 0 {
            gpu.step(1);
            cpu.step(1);
        }
        let (gx, cx) = (gpu.positions(), cpu.positions());
        let (gp, cp) = (gpu.personal_best_f(), cpu.personal_best_f());
        let (gb, cb) = (gpu.bests(), cpu.bests());
        let rel = |a: f32, b: f32| (a - b).abs() / b.abs().max(1e-6);
        for s in 0..params.len() {
            if !live[s] {
                continue;
            }
            let range = s * pop..(s + 1) * pop;
            assert_close_positions(&spec, &gx[range.clone()], &cx[range.clone()], 1e-4);
            for i in range {
                if rel(gp[i], cp[i]) > 1e-4 {
                    let r = evaluate_fitness(&params[s], &cx[i].map(|v| v as f64));
                    assert!(
                        r.min_clearance.abs() < 1e-3,
                        "iteration {iteration} swarm {s} particle {i}: personal best {} vs {} away from any threshold (clearance {})",
                        gp[i], cp[i], r.min_clearance
                    );
                    live[s] = false;
                } else if (gp[i] != gp_prev[i]) != (cp[i] != cp_prev[i]) {
                    assert!(
                        rel(gp[i], gp_prev[i]) < 1e-5 && rel(cp[i], cp_prev[i]) < 1e-5,
                        "iteration {iteration} swarm {s} particle {i}: one side improved its personal best by more than rounding"
                    );
                    live[s] = false;
                }
            }
            if live[s] {
                let (g, c) = (gb[s].f, cb[s].f);
                assert!(
                    rel(g, c) <= 1e-4,
                    "iteration {iteration} swarm {s}: best {g} vs {c}"
                );
                let same_leader = (0..7)
                    .all(|d| (gb[s].x[d] - cb[s].x[d]).abs() <= 1e-4 * (spec.hi[d] - spec.lo[d]));
                live[s] = same_leader;
            }
        }
        (gp_prev, cp_prev) = (gp, cp);
    }
    let aside = live.iter().filter(|l| !**l).count();
    eprintln!("swarms set aside: {aside} of {}", live.len());
    assert!(
        aside <= 3,
        "{aside} of {} swarms parted at a rounding-level decision",
        live.len()
    );
}

#[test]
fn bounds_hold_and_bests_never_get_worse() {
    let seed = rng(8).random::<u32>() as u64;
    let (spec, params) = setup(&["scenario.count=3", "scenario.distribution=random"], seed);
    let mut gpu = GpuSwarms::new(ctx(), &spec, &params).unwrap();
    gpu.init();
    let mut pbest = gpu.personal_best_f();
    let mut gbest = gpu.bests();
    assert!(
        pbest.iter().all(|f| f.is_finite()),
        "every personal best is written"
    );
    for _ in 0..6 {
        gpu.step(5);
        for x in gpu.positions() {
            for (d, &xd) in x.iter().enumerate() {
                let (lo, hi) = (spec.lo[d], spec.hi[d]);
                assert!(xd >= lo && xd <= hi, "dim {d}: {xd} outside [{lo}, {hi}]");
            }
        }
        let p = gpu.personal_best_f();
        assert!(
            p.iter().zip(&pbest).all(|(new, old)| new <= old),
            "a personal best got worse"
        );
        let g = gpu.bests();
        assert!(
            g.iter().zip(&gbest).all(|(new, old)| new.f <= old.f),
            "a swarm best got worse"
        );
        // The swarm best is the best personal best of its swarm.
        for (s, b) in g.iter().enumerate() {
            let m = p[s * spec.population..(s + 1) * spec.population]
                .iter()
                .cloned()
                .fold(f32::MAX, f32::min);
            assert_eq!(b.f, m, "swarm {s}");
        }
        pbest = p;
        gbest = g;
    }
}

#[test]
fn paper_scenario_plans_are_collision_free_in_the_float64_model() {
    let base = rng(9).random::<u32>() as u64;
    let c = Config::load(None, &[]).unwrap();
    for seed in [base, base + 1] {
        let (spec, params) = setup(&[], seed);
        let mut gpu = GpuSwarms::new(ctx(), &spec, &params).unwrap();
        let run = optimise(&mut gpu, &spec, |_| {});
        assert_eq!(run.iterations, 100);
        let best = run.bests[0];
        let r = evaluate_fitness(&c.fitness_params(), &best.x.map(|v| v as f64));
        assert_eq!(
            r.f_ob, 1,
            "seed {seed}: best plan collides in the float64 model ({r:?})"
        );
        assert!(
            r.min_clearance > 0.0,
            "seed {seed}: clearance {}",
            r.min_clearance
        );
        assert!(
            ((r.f - best.f as f64) / r.f).abs() < 1e-4,
            "seed {seed}: f64 {} vs device {}",
            r.f,
            best.f
        );
        // The paper's straight-line cost is 1/(π + 0.785) ≈ 0.25; a detour costs more.
        assert!(r.f < -0.15 && r.f > -0.26, "seed {seed}: f = {}", r.f);
    }
}
