//! The certified planner: a scenario in (the arm's start and goal, the wires), a timed joint
//! path out that provably keeps every link beyond its threshold from every wire along the
//! whole continuous motion ([`certify`]), within the configured joint velocity and
//! acceleration limits ([`timing`]).
//!
//! Three methods ([`PlanMethod`]):
//! - `policy`: roll out an exported policy's mean action in the env (the config's, with its
//!   shield) from the start; a rollout that reaches the goal region is closed with a straight
//!   segment to the exact goal, resampled to `planner.joint_step` and certified.
//! - `pso`: the swarm of `[pso]` on the scenario; its best sextic sampled into waypoints at
//!   most `planner.joint_step` apart on every joint, and certified.
//! - `hybrid` (the default): the policy's path when it certifies; otherwise the swarm with the
//!   policy's path fitted as a sextic among its particles, its best certified every
//!   `planner.check_every` iterations and the first certified one returned; otherwise no path.
//!
//! A path that is not certified is never returned as a plan: [`Planner::plan`] gives an
//! [`Unplanned`] with the best clearance any candidate reached instead.

pub mod actor;
pub mod certify;
pub mod request;
mod sextic;
pub mod swarm;
pub mod timing;
pub use sextic::{fit_sextic, sextic_waypoints};

use crate::config::Config;
pub use crate::config::{PlanMethod, PlannerConfig};
use crate::env::{cpu::CpuEnv, Outcome, VecEnv};
use crate::error::InputError;
use crate::model::{FitnessParams, Sextic, Wire, DIMS, JOINTS};
use crate::problem::scenario::Scenario;
use crate::problem::Problem;
use crate::pso::{cpu::CpuSwarms, optimise, SwarmProblem, Swarms};
use crate::run::Run;
use crate::simd::Isa;
use actor::HostActor;
use certify::{Certificate, CertifyLimits, PathChecker};
use serde::Serialize;
use std::time::Instant;

pub use crate::model::MAX_COORDINATE;

/// The most wires one scenario may have.
pub const MAX_WIRES: usize = 256;

/// What one stage of a plan tried.
#[derive(Debug, Clone, Serialize)]
pub struct Stage {
    /// `policy`, `pso` or `pso_seeded`.
    pub stage: &'static str,
    /// How the policy's episode ended (policy stages).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub outcome: Option<Outcome>,
    /// Swarm iterations run (swarm stages).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub iterations: Option<usize>,
    /// Whether its candidate certified.
    pub certified: bool,
    /// Its candidate's smallest evaluated clearance (cm; +∞ with no wires, as null).
    pub min_clearance: Option<f64>,
    /// Wall time of the stage (s).
    pub seconds: f64,
}

/// A certified, timed plan.
#[derive(Debug, Clone, Serialize)]
pub struct Plan {
    /// The method asked for.
    pub method: PlanMethod,
    /// The stage whose path this is (`policy`, `pso` or `pso_seeded`).
    pub source: &'static str,
    /// Joint waypoints from the start to exactly the goal, linear motion between them.
    pub waypoints: Vec<[f64; JOINTS]>,
    /// Their times (s), from 0.
    pub times: Vec<f64>,
    /// The last time (s).
    pub duration: f64,
    /// Σ ‖q_{k+1} − q_k‖₂ (rad).
    pub path_length: f64,
    /// Mean squared third difference of the waypoints (rad² per step³).
    pub jerk: f64,
    /// The certificate of the waypoints' motion.
    pub certificate: Certificate,
    /// What was tried.
    pub stages: Vec<Stage>,
    /// Wall time of the whole plan (s).
    pub latency_s: f64,
}

/// No certified path.
#[derive(Debug, Clone, Serialize)]
pub struct Unplanned {
    /// The method asked for.
    pub method: PlanMethod,
    /// Why.
    pub reason: String,
    /// The best smallest clearance any candidate reached (cm; null when none had a path).
    pub best_clearance: Option<f64>,
    /// What was tried.
    pub stages: Vec<Stage>,
    /// Wall time (s).
    pub latency_s: f64,
}

/// A planner for one config (arm, env, swarm, planner settings) and optionally a policy.
pub struct Planner {
    /// The config's run on a single scenario (the problem's arm, reward, env and swarm).
    run: Run,
    actor: Option<HostActor>,
    isa: Isa,
}

/// A candidate path and its certificate.
struct Candidate {
    waypoints: Vec<[f64; JOINTS]>,
    certificate: Certificate,
}

impl Planner {
    /// A planner for `config` (its `[planner]`, `[pso]`, `[env]` and arm) with the policy
    /// `actor` (needed by the `policy` and `hybrid` methods). The policy sees what the config's
    /// env observes: `config.env.observation` must be the policy's.
    pub fn new(config: &Config, actor: Option<HostActor>) -> Result<Planner, InputError> {
        if let Some(a) = &actor {
            if a.obs_width() != config.env.observation.width() {
                return Err(InputError::new(
                    "env.observation",
                    config.env.observation.name(),
                    format!("the policy's observation ({} values)", a.obs_width()),
                ));
            }
        }
        let mut one = config.clone();
        one.scenario.count = 1;
        one.scenario.distribution = crate::config::Distribution::Fixed;
        Ok(Planner {
            run: Run::resolve(one)?,
            actor,
            isa: Isa::detect(),
        })
    }

    /// The config it plans with (its scenario the configured one).
    pub fn config(&self) -> &Config {
        &self.run.config
    }

    /// The resolved run it plans with.
    pub fn run(&self) -> &Run {
        &self.run
    }

    /// Checks a scenario before planning it: finite numbers, coordinates within
    /// ±[`MAX_COORDINATE`], radii ≥ 0, at most [`MAX_WIRES`] wires, start and goal inside
    /// the joint limits.
    pub fn validate(&self, s: &Scenario) -> Result<(), InputError> {
        let r = &self.run.config.robot;
        for (name, q) in [("start", &s.start), ("goal", &s.goal)] {
            for (j, &x) in q.iter().enumerate() {
                if !(x > r.q_min[j] && x < r.q_max[j]) {
                    return Err(InputError::new(
                        format!("{name}[{j}]"),
                        x,
                        format!("inside the joint limits ({}, {})", r.q_min[j], r.q_max[j]),
                    ));
                }
            }
        }
        if s.wires.len() > MAX_WIRES {
            return Err(InputError::new(
                "wires",
                format!("{} wires", s.wires.len()),
                format!("at most {MAX_WIRES}"),
            ));
        }
        for (w, wire) in s.wires.iter().enumerate() {
            for (end, p) in [("from", &wire.from), ("to", &wire.to)] {
                for (c, &x) in p.iter().enumerate() {
                    if x.is_nan() || x.abs() > MAX_COORDINATE {
                        return Err(InputError::new(
                            format!("wires[{w}].{end}[{c}]"),
                            x,
                            format!(
                                "a finite coordinate within ±{MAX_COORDINATE:e} cm (beyond, the \
                                 clearance loses the precision a certificate needs)"
                            ),
                        ));
                    }
                }
            }
            if !(0.0..=MAX_COORDINATE).contains(&wire.radius) {
                return Err(InputError::new(
                    format!("wires[{w}].radius"),
                    wire.radius,
                    format!("a finite radius in [0, {MAX_COORDINATE:e}] cm"),
                ));
            }
        }
        Ok(())
    }

    /// The certified check of `path` in scenario `s` (the config's arm, radii, limits and
    /// `planner.clearance`).
    pub fn certify(&self, s: &Scenario, path: &[[f64; JOINTS]]) -> Certificate {
        self.checker(&s.wires).check(path)
    }

    fn checker<'a>(&'a self, wires: &'a [Wire]) -> PathChecker<'a> {
        let r = &self.run.problem.reward;
        PathChecker::new(
            &self.run.problem.robot,
            wires,
            r.link_radius,
            r.safety_margin,
            r.q_min,
            r.q_max,
            CertifyLimits {
                min_step: self.run.config.planner.min_step,
                clearance: self.run.config.planner.clearance,
            },
        )
    }

    /// Plans scenario `s` with `method` (validated first: an invalid scenario is an error,
    /// not an [`Unplanned`]).
    pub fn plan(
        &self,
        s: &Scenario,
        method: PlanMethod,
    ) -> Result<Result<Plan, Unplanned>, InputError> {
        // On a pool thread: the env's and the swarm's parallel loops then run there, instead
        // of each waking the pool from outside (a round trip per env step).
        rayon::scope(|_| self.plan_here(s, method))
    }

    fn plan_here(
        &self,
        s: &Scenario,
        method: PlanMethod,
    ) -> Result<Result<Plan, Unplanned>, InputError> {
        self.validate(s)?;
        if method != PlanMethod::Pso && self.actor.is_none() {
            return Err(InputError::new(
                "method",
                method.name(),
                "`pso` without a policy (the policy and hybrid methods need --policy FILE)",
            ));
        }
        let t0 = Instant::now();
        let mut stages = Vec::new();
        let mut best: Option<f64> = None;
        let mut found = None;
        let mut seed_path = None;
        if method != PlanMethod::Pso {
            let t = Instant::now();
            let (path, outcome) = self.rollout(s);
            let candidate = (outcome == Outcome::Success).then(|| self.candidate(s, &path));
            let certified = candidate.as_ref().is_some_and(|c| c.certificate.certified);
            let clearance = candidate.as_ref().map(|c| c.certificate.min_clearance);
            stages.push(stage(
                "policy",
                Some(outcome),
                None,
                certified,
                clearance,
                t,
            ));
            note_best(&mut best, clearance);
            if certified {
                found = candidate.map(|c| ("policy", c));
            }
            seed_path = Some(path);
        }
        if found.is_none() && method != PlanMethod::Policy {
            let t = Instant::now();
            let seeded = method == PlanMethod::Hybrid;
            let (c, iterations) = self.swarm(s, seed_path.as_deref().filter(|_| seeded));
            let name = if seeded { "pso_seeded" } else { "pso" };
            let clearance = Some(c.certificate.min_clearance);
            let certified = c.certificate.certified;
            stages.push(stage(name, None, Some(iterations), certified, clearance, t));
            note_best(&mut best, clearance);
            if certified {
                found = Some((name, c));
            }
        }
        let latency_s = t0.elapsed().as_secs_f64();
        let Some((source, c)) = found else {
            return Ok(Err(Unplanned {
                method,
                reason: "no certified path found".into(),
                best_clearance: best.filter(|b| b.is_finite()),
                stages,
                latency_s,
            }));
        };
        let p = &self.run.config.planner;
        let vmax: [f64; JOINTS] = std::array::from_fn(|j| p.max_velocity[j]);
        let amax: [f64; JOINTS] = std::array::from_fn(|j| p.max_acceleration[j]);
        let times = timing::time_parameterise(&c.waypoints, &vmax, &amax);
        let (path_length, jerk) = crate::train::eval::path_metrics(&c.waypoints);
        Ok(Ok(Plan {
            method,
            source,
            duration: *times.last().unwrap_or(&0.0),
            times,
            path_length,
            jerk,
            waypoints: c.waypoints,
            certificate: c.certificate,
            stages,
            latency_s: t0.elapsed().as_secs_f64(),
        }))
    }

    /// `path` closed to the exact goal, resampled to the joint step, and its certificate.
    fn candidate(&self, s: &Scenario, path: &[[f64; JOINTS]]) -> Candidate {
        let mut path = path.to_vec();
        if path.last() != Some(&s.goal) {
            path.push(s.goal);
        }
        let waypoints = timing::resample(&path, self.run.config.planner.joint_step);
        Candidate {
            certificate: self.certify(s, &waypoints),
            waypoints,
        }
    }

    /// The policy's deterministic episode on `s` from its exact start: the joint path (start
    /// first) and how the episode ended.
    fn rollout(&self, s: &Scenario) -> (Vec<[f64; JOINTS]>, Outcome) {
        let actor = self.actor.as_ref().expect("checked by plan");
        // The arm, reward and limits are the problem's; the one scenario is `s`.
        let mut setup = self.run.env.on(vec![s.clone()]);
        setup.start_noise = 0.0;
        let mut env = CpuEnv::new(setup);
        let mut path = vec![s.start];
        let mut obs = vec![0f32; actor.obs_width()];
        for _ in 0..self.run.config.env.max_episode_steps {
            for (o, &x) in obs.iter_mut().zip(env.observations_f64()[0].iter()) {
                *o = x as f32;
            }
            let a = actor.act(&obs);
            let b = env.step(&[a]);
            if let Some(e) = b.episode[0] {
                path.push(std::array::from_fn(|j| b.next_obs[0][j] as f64));
                return (path, e.outcome);
            }
            path.push(std::array::from_fn(|j| env.observations_f64()[0][j]));
        }
        (path, Outcome::Timeout)
    }

    fn problem_of(&self, s: &Scenario) -> Problem {
        Problem {
            scenarios: vec![s.clone()],
            rejections: 0,
            ..self.run.problem.clone()
        }
    }

    /// The swarm on `s` (with `seed` fitted among its particles, returning the first certified
    /// best every `planner.check_every` iterations; without it, the whole `[pso]` run): the
    /// last candidate and the iterations run.
    fn swarm(&self, s: &Scenario, seed: Option<&[[f64; JOINTS]]>) -> (Candidate, usize) {
        let problem = self.problem_of(s);
        let sp = SwarmProblem::new(&problem, self.run.pso.clone(), self.run.clearance_guard);
        let params = &sp.params[0];
        let mut swarms = CpuSwarms::on(&sp.spec, sp.swarm_params.clone(), self.isa);
        let to_candidate = |x: [f32; DIMS]| {
            let x = x.map(f64::from);
            let w = sextic_waypoints(params, &x, self.run.config.planner.joint_step);
            Candidate {
                certificate: self.certify(s, &w),
                waypoints: w,
            }
        };
        let Some(path) = seed else {
            let run = optimise(&mut swarms, &sp.spec, |_| {});
            return (to_candidate(run.bests[0].x), run.iterations);
        };
        swarms.plant(0, vec![fit_sextic(params, &sp.spec, path)]);
        swarms.init();
        let (every, budget) = (self.run.config.planner.check_every, sp.spec.iterations);
        let mut done = 0;
        // The last best certified, kept: a best that has not moved is not certified again.
        let mut last: Option<([f32; DIMS], Candidate)> = None;
        loop {
            let best = swarms.bests()[0];
            let fresh = last.as_ref().is_none_or(|(x, _)| *x != best.x);
            if fresh && (best.f < 0.0 || done >= budget) {
                let c = to_candidate(best.x);
                if c.certificate.certified || done >= budget {
                    return (c, done);
                }
                last = Some((best.x, c));
            }
            if done >= budget {
                let (_, c) = last.expect("a best that did not move was certified before");
                return (c, done);
            }
            let n = every.min(budget - done);
            swarms.step(n);
            done += n;
        }
    }
}

fn stage(
    name: &'static str,
    outcome: Option<Outcome>,
    iterations: Option<usize>,
    certified: bool,
    clearance: Option<f64>,
    t: Instant,
) -> Stage {
    Stage {
        stage: name,
        outcome,
        iterations,
        certified,
        min_clearance: clearance.filter(|c| c.is_finite()),
        seconds: t.elapsed().as_secs_f64(),
    }
}

fn note_best(best: &mut Option<f64>, c: Option<f64>) {
    if let Some(c) = c {
        *best = Some(best.map_or(c, |b| b.max(c)));
    }
}
