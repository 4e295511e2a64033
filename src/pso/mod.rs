//! Particle swarm optimisation of the sextic decision vector (SPEC §4), a swarm per scenario.
//!
//! Kennedy–Eberhart with inertia: `v ← w v + c1 r1 (pbest − x) + c2 r2 (gbest − x)` with
//! `r1, r2 ~ U(0,1)` per particle and dimension from the counter-based [`crate::pso::rng`], the
//! velocity clamped to `velocity_clamp × range` per dimension, positions clamped to the box.
//! Order of one run: initialise (uniform positions and velocities), evaluate, set bests; then
//! per iteration: move, evaluate, update personal and swarm bests.
//!
//! The optimiser sees [`Swarms`], never wgpu: [`cpu::CpuSwarms`] (rayon over the model) and the
//! device implementation in `crate::pso::gpu` run the same algorithm with the same random
//! numbers. The driver [`optimise`] steps them, reads back only the swarm bests every
//! `report_every` iterations, and stops on the tolerance.

pub mod cpu;
pub mod gpu;
pub mod rng;

use crate::config::Config;
use crate::model::DIMS;
use crate::model::{FitnessParams, JOINTS};
use crate::problem::Problem;
use std::time::Instant;

/// The swarm's constants.
#[derive(Debug, Clone, PartialEq)]
pub struct PsoSpec {
    /// Particles per swarm.
    pub population: usize,
    /// Iteration budget.
    pub iterations: usize,
    /// w.
    pub inertia: f32,
    /// c1.
    pub c1: f32,
    /// c2.
    pub c2: f32,
    /// Lower bounds of (a6_1..a6_6, T).
    pub lo: [f32; DIMS],
    /// Upper bounds.
    pub hi: [f32; DIMS],
    /// Velocity limits per dimension.
    pub vmax: [f32; DIMS],
    /// Seed of the random factors.
    pub seed: u64,
    /// Relative improvement below which the run stops (0: never).
    pub tolerance: f64,
    /// Iterations the tolerance is measured over.
    pub patience: usize,
    /// Iterations between read-backs of the swarm bests.
    pub report_every: usize,
}

impl PsoSpec {
    /// The spec of `[pso]` and `[trajectory]`, seeded by `run.seed`.
    pub fn from_config(c: &Config) -> PsoSpec {
        let t = &c.trajectory;
        let mut lo = [t.a6_min as f32; DIMS];
        let mut hi = [t.a6_max as f32; DIMS];
        lo[JOINTS] = t.duration_min as f32;
        hi[JOINTS] = t.duration_max as f32;
        let vmax = std::array::from_fn(|d| (c.pso.velocity_clamp * (hi[d] - lo[d]) as f64) as f32);
        PsoSpec {
            population: c.pso.population,
            iterations: c.pso.iterations,
            inertia: c.pso.inertia as f32,
            c1: c.pso.c1 as f32,
            c2: c.pso.c2 as f32,
            lo,
            hi,
            vmax,
            seed: c.run.seed,
            tolerance: c.pso.tolerance,
            patience: c.pso.patience,
            report_every: c.pso.report_every,
        }
    }
}

/// The fitness the swarms optimise for each scenario: the scenario's own, with the optimiser's
/// clearance guard added to the safety margin, but never more than half the clearance its
/// start and goal have ([`endpoint_margin`]). A plan's first and last samples are the start
/// and the goal, so a larger guard would count every plan of that scenario as touching a wire
/// and leave its swarm nothing to optimise (P-SAC's `psac.plan_margin` raises the guard to
/// 1 cm, more than some drawn starts have).
pub fn guarded(params: &[FitnessParams], guard: f64) -> Vec<FitnessParams> {
    params
        .iter()
        .map(|p| FitnessParams {
            safety_margin: p.safety_margin + guard.min(0.5 * endpoint_margin(p)),
            ..p.clone()
        })
        .collect()
}

/// The smaller of the start's and the goal's smallest link margin (cm beyond r_L + r_O +
/// r_safe); +∞ with no wires.
pub fn endpoint_margin(p: &FitnessParams) -> f64 {
    [p.start, p.goal]
        .iter()
        .map(|q| {
            crate::model::link_clearance(
                &p.robot.joint_points(q),
                &p.wires,
                p.link_radius,
                p.safety_margin,
            )
            .min_margin()
        })
        .fold(f64::INFINITY, f64::min)
}

/// Everything a run of the problem's swarms needs: their fitness parameters as the float64
/// model scores plans, the same with the clearance guard (what the swarms see), and the swarm
/// constants.
#[derive(Debug, Clone)]
pub struct SwarmProblem {
    /// Fitness parameters per scenario (no guard): how plans are reported.
    pub params: Vec<FitnessParams>,
    /// The same with `pso.clearance_guard` added: what the swarms optimise.
    pub swarm_params: Vec<FitnessParams>,
    /// The swarm constants.
    pub spec: PsoSpec,
}

impl SwarmProblem {
    /// A swarm per scenario of `problem` with the constants `spec`, optimising with `guard` cm
    /// of clearance added to the safety margin (see [`guarded`]).
    pub fn new(problem: &Problem, spec: PsoSpec, guard: f64) -> SwarmProblem {
        let params: Vec<FitnessParams> = problem
            .scenarios
            .iter()
            .map(|s| problem.fitness_for(s))
            .collect();
        let swarm_params = guarded(&params, guard);
        SwarmProblem {
            params,
            swarm_params,
            spec,
        }
    }

    /// The swarms of `config`'s `[pso]` (its seed `run.seed`, its guard `pso.clearance_guard`)
    /// on `problem`.
    pub fn of(config: &Config, problem: &Problem) -> SwarmProblem {
        SwarmProblem::new(
            problem,
            PsoSpec::from_config(config),
            config.pso.clearance_guard,
        )
    }
}

/// A swarm's best so far.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SwarmBest {
    /// Its position.
    pub x: [f32; DIMS],
    /// Its fitness (float32, guarded).
    pub f: f32,
}

/// Many swarms, stepping together. Implementations keep their state where they compute.
pub trait Swarms {
    /// Number of swarms (one per scenario).
    fn swarms(&self) -> usize;
    /// Initialises positions and velocities, evaluates them and sets the bests.
    fn init(&mut self);
    /// Runs `iterations` iterations (move, evaluate, update bests) without reading anything back.
    fn step(&mut self, iterations: usize);
    /// The best of every swarm (a read-back).
    fn bests(&mut self) -> Vec<SwarmBest>;
    /// Every particle's position (for tests and diagnostics; a read-back).
    fn positions(&mut self) -> Vec<[f32; DIMS]>;
    /// Every particle's personal best fitness (for tests and diagnostics; a read-back).
    fn personal_best_f(&mut self) -> Vec<f32>;
    /// Where the swarms run, for reports.
    fn backend(&self) -> String;
}

/// What a progress report carries.
#[derive(Debug, Clone, Copy)]
pub struct Progress {
    /// Iterations done.
    pub iteration: usize,
    /// Iteration budget.
    pub iterations: usize,
    /// The smallest f over swarms.
    pub best_f: f32,
    /// Fraction of swarms whose best is collision-free (f < 0).
    pub feasible_fraction: f64,
}

/// The outcome of [`optimise`].
#[derive(Debug, Clone)]
pub struct PsoRun {
    /// The best of each swarm.
    pub bests: Vec<SwarmBest>,
    /// Iterations run (fewer than the budget when the tolerance stopped it).
    pub iterations: usize,
    /// Wall time (s), initialisation included.
    pub wall_s: f64,
    /// Fitness evaluations done, over all swarms.
    pub evaluations: u64,
}

fn progress_of(bests: &[SwarmBest], iteration: usize, iterations: usize) -> Progress {
    Progress {
        iteration,
        iterations,
        best_f: bests.iter().map(|b| b.f).fold(f32::INFINITY, f32::min),
        feasible_fraction: bests.iter().filter(|b| b.f < 0.0).count() as f64
            / bests.len().max(1) as f64,
    }
}

/// The swarms of `spec` over `swarm_params` (one per scenario) where `backend` runs them: the
/// rayon CPU swarms, or the WGSL swarms on its device. The one place the choice is made.
pub fn open<'b>(
    spec: &PsoSpec,
    swarm_params: Vec<FitnessParams>,
    backend: &'b crate::gpu::device::Backend,
) -> Result<Box<dyn Swarms + 'b>, crate::error::InputError> {
    Ok(match backend {
        crate::gpu::device::Backend::Cpu => Box::new(cpu::CpuSwarms::new(spec, swarm_params)),
        crate::gpu::device::Backend::Gpu(ctx) => {
            Box::new(gpu::GpuSwarms::new(ctx, spec, &swarm_params)?)
        }
    })
}

/// Runs the swarms to the budget or the tolerance (or a stop asked for), reporting every
/// `report_every` iterations.
pub fn optimise(
    swarms: &mut dyn Swarms,
    spec: &PsoSpec,
    mut on_progress: impl FnMut(&Progress),
) -> PsoRun {
    let start = Instant::now();
    swarms.init();
    let mut done = 0;
    let mut history: Vec<(usize, Vec<SwarmBest>)> = vec![(0, swarms.bests())];
    on_progress(&progress_of(&history[0].1, 0, spec.iterations));
    // A stop asked for (SIGINT, SIGTERM) ends the run at the next report, with its bests.
    while done < spec.iterations && !crate::error::stop_asked() {
        let n = spec.report_every.min(spec.iterations - done);
        swarms.step(n);
        done += n;
        let bests = swarms.bests();
        on_progress(&progress_of(&bests, done, spec.iterations));
        // Stop when no swarm improved by more than the tolerance over `patience` iterations.
        let stalled = spec.tolerance > 0.0
            && history
                .iter()
                .rev()
                .find(|(it, _)| done - it >= spec.patience)
                .is_some_and(|(_, old)| {
                    old.iter().zip(&bests).all(|(o, b)| {
                        (o.f as f64 - b.f as f64)
                            <= spec.tolerance * (o.f as f64).abs().max(f64::MIN_POSITIVE)
                    })
                });
        history.push((done, bests));
        if stalled {
            break;
        }
    }
    let bests = history.pop().expect("at least the initial bests").1;
    PsoRun {
        evaluations: (swarms.swarms() * spec.population * (done + 1)) as u64,
        bests,
        iterations: done,
        wall_s: start.elapsed().as_secs_f64(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper_swarm(sets: &[&str]) -> (PsoSpec, cpu::CpuSwarms) {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        let c = Config::load(None, &sets).unwrap();
        let spec = PsoSpec::from_config(&c);
        let swarms =
            cpu::CpuSwarms::new(&spec, guarded(&[c.fitness_params()], c.pso.clearance_guard));
        (spec, swarms)
    }

    #[test]
    fn the_guard_never_exceeds_half_the_start_and_goal_clearance() {
        let c = Config::load(None, &[]).unwrap();
        let p = c.fitness_params();
        // The paper's goal: link 4 is 2.36 cm beyond its threshold.
        let m = endpoint_margin(&p);
        assert!((m - 2.3639).abs() < 1e-3, "{m}");
        let g = |guard: f64| guarded(std::slice::from_ref(&p), guard)[0].safety_margin;
        assert_eq!(g(0.05), p.safety_margin + 0.05);
        assert_eq!(g(1.0), p.safety_margin + 1.0);
        assert_eq!(g(3.0), p.safety_margin + 0.5 * m);
        // With no wire nothing is near: the guard as asked.
        let open = FitnessParams {
            wires: Vec::new(),
            ..p.clone()
        };
        assert_eq!(endpoint_margin(&open), f64::INFINITY);
        assert_eq!(
            guarded(&[open], 3.0)[0].safety_margin,
            p.safety_margin + 3.0
        );
    }

    #[test]
    fn tolerance_stops_a_stalled_run() {
        // A huge tolerance: after `patience` iterations no swarm can have improved by more.
        let (spec, mut s) =
            paper_swarm(&["pso.tolerance=10", "pso.patience=10", "pso.report_every=5"]);
        let run = optimise(&mut s, &spec, |_| {});
        assert_eq!(run.iterations, 10);
        assert_eq!(run.evaluations, 200 * 11);
        // No tolerance: the whole budget.
        let (spec, mut s) = paper_swarm(&["pso.iterations=25", "pso.report_every=10"]);
        let mut seen = Vec::new();
        let run = optimise(&mut s, &spec, |p| seen.push(p.iteration));
        assert_eq!(run.iterations, 25);
        assert_eq!(
            seen,
            vec![0, 10, 20, 25],
            "progress at the start and every report_every"
        );
    }

    #[test]
    fn velocity_limits_follow_the_box() {
        let (spec, _) = paper_swarm(&[]);
        for d in 0..DIMS {
            assert!((spec.vmax[d] - 0.2 * (spec.hi[d] - spec.lo[d])).abs() < 1e-7);
        }
        assert_eq!((spec.lo[6], spec.hi[6]), (2.0, 5.0));
    }
}
