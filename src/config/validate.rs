//! [`Config::validate`]: every value checked, all problems reported together.

use super::memory::{available_memory, Available};
use super::validator::{fmt_vec, Validator};
use super::{Config, ConfigError};
use crate::error::InputError;
use crate::model::{self, JOINTS};

/// Most CPU threads `run.threads` may ask for.
pub const MAX_THREADS: usize = 1024;

impl Config {
    /// Checks every value; all problems are reported together.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let mut v = Validator::default();
        self.validate_values(&mut v);
        self.validate_ranges(&mut v);
        self.validate_memory(&mut v, available_memory());
        if v.errors.is_empty() {
            // Geometry is only meaningful once the numbers themselves are sane.
            self.validate_clearance(&mut v);
        }
        if v.errors.is_empty() {
            Ok(())
        } else {
            Err(ConfigError::Invalid(v.errors))
        }
    }

    /// Every section's values, section by section (the order of the errors).
    fn validate_values(&self, v: &mut Validator) {
        self.validate_planner(v);
        self.validate_robot(v);
        self.validate_scenario(v);
        self.validate_trajectory(v);
        self.validate_pso(v);
        self.validate_env(v);
        self.validate_reward(v);
        self.validate_sac(v);
        self.validate_psac(v);
        self.validate_train(v);
    }

    /// The arm: its DH table and joint limits.
    fn validate_robot(&self, v: &mut Validator) {
        let r = &self.robot;
        if r.dh.len() != JOINTS {
            v.fail(
                "robot.dh",
                format!("{} rows", r.dh.len()),
                "exactly 6 rows (one per joint)",
            );
        }
        for (i, row) in r.dh.iter().enumerate() {
            for (name, x) in [
                ("alpha", row.alpha),
                ("d", row.d),
                ("a", row.a),
                ("offset", row.offset),
            ] {
                v.finite(&format!("robot.dh[{i}].{name}"), x);
            }
        }
        v.joint_vec("robot.q_min", &r.q_min);
        v.joint_vec("robot.q_max", &r.q_max);
        if r.q_min.len() == JOINTS && r.q_max.len() == JOINTS {
            for i in 0..JOINTS {
                if r.q_min[i].is_finite() && r.q_max[i].is_finite() {
                    v.below(
                        (&format!("robot.q_min[{i}]"), r.q_min[i]),
                        (&format!("robot.q_max[{i}]"), r.q_max[i]),
                    );
                }
            }
        }
        v.non_negative("robot.link_radius", r.link_radius);
    }

    /// Start, goal, wires and the random distribution.
    fn validate_scenario(&self, v: &mut Validator) {
        let r = &self.robot;
        let s = &self.scenario;
        for (name, q) in [("scenario.start", &s.start), ("scenario.goal", &s.goal)] {
            if v.joint_vec(name, q) && r.q_min.len() == JOINTS && r.q_max.len() == JOINTS {
                for (i, (&x, (&lo, &hi))) in q.iter().zip(r.q_min.iter().zip(&r.q_max)).enumerate()
                {
                    if x <= lo || x >= hi {
                        v.fail(
                            &format!("{name}[{i}]"),
                            x,
                            format!("inside the joint limits ({lo}, {hi}) (exclusive)"),
                        );
                    }
                }
            }
        }
        if s.start == s.goal && s.start.len() == JOINTS {
            v.fail(
                "scenario.goal",
                fmt_vec(&s.goal),
                "a configuration different from scenario.start",
            );
        }
        v.non_negative("scenario.wire_radius", s.wire_radius);
        v.non_negative("scenario.safety_margin", s.safety_margin);
        for (w, wire) in s.wires.iter().enumerate() {
            for c in 0..3 {
                v.coordinate(&format!("scenario.wires[{w}].from[{c}]"), wire.from[c]);
                v.coordinate(&format!("scenario.wires[{w}].to[{c}]"), wire.to[c]);
            }
            if let Some(radius) = wire.radius {
                if v.non_negative(&format!("scenario.wires[{w}].radius"), radius) {
                    v.coordinate(&format!("scenario.wires[{w}].radius"), radius);
                }
            }
        }
        v.coordinate("scenario.wire_radius", s.wire_radius);

        v.at_least("scenario.count", s.count, 1);
        let r = &s.random;
        if !(r.spread.is_finite() && r.spread >= 0.0) {
            v.fail(
                "scenario.random.spread",
                r.spread,
                "a finite number >= 0 (rad)",
            );
        }
        v.not_above(
            ("scenario.random.wires_min", r.wires_min as f64),
            ("scenario.random.wires_max", r.wires_max as f64),
        );
        for c in 0..3 {
            let (lo, hi) = (r.wire_box_min[c], r.wire_box_max[c]);
            let lo_ok = v.coordinate(&format!("scenario.random.wire_box_min[{c}]"), lo);
            let hi_ok = v.coordinate(&format!("scenario.random.wire_box_max[{c}]"), hi);
            if lo_ok && hi_ok && lo >= hi {
                v.fail(
                    &format!("scenario.random.wire_box_min[{c}]"),
                    lo,
                    format!("finite and less than scenario.random.wire_box_max[{c}] = {hi}"),
                );
            }
        }
        v.ordered(
            ("scenario.random.wire_radius_min", r.wire_radius_min),
            ("scenario.random.wire_radius_max", r.wire_radius_max),
            Validator::non_negative,
        );
        v.at_least("scenario.random.max_rejections", r.max_rejections, 1);
    }

    /// The sextic family's boundary conditions and durations.
    fn validate_trajectory(&self, v: &mut Validator) {
        let t = &self.trajectory;
        v.joint_vec("trajectory.start_velocity", &t.start_velocity);
        v.joint_vec("trajectory.start_acceleration", &t.start_acceleration);
        v.joint_vec("trajectory.goal_velocity", &t.goal_velocity);
        v.joint_vec("trajectory.goal_acceleration", &t.goal_acceleration);
        if v.finite("trajectory.a6_min", t.a6_min) && v.finite("trajectory.a6_max", t.a6_max) {
            v.below(
                ("trajectory.a6_min", t.a6_min),
                ("trajectory.a6_max", t.a6_max),
            );
        }
        if v.positive("trajectory.duration_min", t.duration_min)
            && v.positive("trajectory.duration_max", t.duration_max)
        {
            v.below(
                ("trajectory.duration_min", t.duration_min),
                ("trajectory.duration_max", t.duration_max),
            );
        }
    }

    /// The swarm.
    fn validate_pso(&self, v: &mut Validator) {
        let p = &self.pso;
        v.at_least("pso.population", p.population, 1);
        v.at_least("pso.iterations", p.iterations, 1);
        v.non_negative("pso.inertia", p.inertia);
        v.non_negative("pso.c1", p.c1);
        v.non_negative("pso.c2", p.c2);
        if !(p.velocity_clamp > 0.0 && p.velocity_clamp <= 1.0) {
            v.fail(
                "pso.velocity_clamp",
                p.velocity_clamp,
                "a fraction in (0, 1] of each range",
            );
        }
        v.at_least("pso.samples", p.samples, 2);
        let e1 = v.non_negative("pso.eta1", p.eta1);
        let e2 = v.non_negative("pso.eta2", p.eta2);
        if e1 && e2 && p.eta1 + p.eta2 <= 0.0 {
            v.fail("pso.eta1", p.eta1, "pso.eta1 and pso.eta2 not both zero");
        }
        v.non_negative("pso.penalty", p.penalty);
        v.non_negative("pso.tolerance", p.tolerance);
        v.at_least("pso.patience", p.patience, 1);
        v.at_least("pso.report_every", p.report_every, 1);
        v.non_negative("pso.clearance_guard", p.clearance_guard);
    }

    /// The reward's terms, each by its rule, and the guide's clip ordered.
    fn validate_reward(&self, v: &mut Validator) {
        use crate::model::Rule;
        let mut valid = std::collections::BTreeMap::new();
        for (key, x, rule) in self.reward.rules() {
            let field = format!("reward.{key}");
            let ok = match rule {
                Rule::Finite => v.finite(&field, x),
                Rule::Positive => v.positive(&field, x),
                Rule::NonNegative => v.non_negative(&field, x),
            };
            valid.insert(key, (field, x, ok));
        }
        if let (Some((lo, a, true)), Some((hi, b, true))) =
            (valid.get("guide_clip_min"), valid.get("guide_clip_max"))
        {
            v.not_above((lo, *a), (hi, *b));
        }
    }

    /// The environment.
    fn validate_env(&self, v: &mut Validator) {
        let e = &self.env;
        v.at_least("env.num_envs", e.num_envs, 1);
        v.positive("env.step_size", e.step_size);
        v.positive("env.success_tolerance", e.success_tolerance);
        v.at_least("env.max_episode_steps", e.max_episode_steps, 1);
        if self.sac.wire_feature_range != 0.0 {
            v.positive("sac.wire_feature_range", self.sac.wire_feature_range);
            if !e.observation.has_wire_vectors() {
                v.errors.push(InputError::new(
                    "sac.wire_feature_range",
                    self.sac.wire_feature_range,
                    "needs env.observation = \"extended\" or \"gradient\" (the wire vectors it \
                     transforms)",
                ));
            }
        }
        v.positive("env.distance_cap", e.distance_cap);
        v.non_negative("env.shield_margin", e.shield_margin);
        if e.cpu_engine == super::CpuEngine::Simd {
            if e.shield_margin > 0.0 {
                v.errors.push(InputError::new(
                    "env.shield_margin",
                    e.shield_margin,
                    "must be 0 with env.cpu_engine = \"simd\" (the vectorised env has no \
                     shield; use env.cpu_engine = \"f64\")",
                ));
            }
            if e.observation == model::Observation::Gradient {
                v.errors.push(InputError::new(
                    "env.observation",
                    "gradient",
                    "\"paper\" or \"extended\" with env.cpu_engine = \"simd\" (use \
                     env.cpu_engine = \"f64\" for the gradient observation)",
                ));
            }
        }
    }

    /// The learner (and the start noise, checked after it).
    fn validate_sac(&self, v: &mut Validator) {
        let a = &self.sac;
        if !(a.gamma >= 0.0 && a.gamma < 1.0) {
            v.fail("sac.gamma", a.gamma, "a discount in [0, 1)");
        }
        if !(a.tau > 0.0 && a.tau <= 1.0) {
            v.fail("sac.tau", a.tau, "a Polyak coefficient in (0, 1]");
        }
        v.at_least("sac.batch_size", a.batch_size, 1);
        if a.hidden.is_empty() || a.hidden.contains(&0) {
            v.fail(
                "sac.hidden",
                format!("{:?}", a.hidden),
                "one or more layer widths, each at least 1",
            );
        }
        v.positive("sac.actor_lr", a.actor_lr);
        v.positive("sac.critic_lr", a.critic_lr);
        v.positive("sac.alpha_lr", a.alpha_lr);
        v.positive("sac.initial_alpha", a.initial_alpha);
        v.finite("sac.target_entropy", a.target_entropy);
        if a.buffer_size < a.batch_size.max(1) {
            v.fail(
                "sac.buffer_size",
                a.buffer_size,
                format!("at least sac.batch_size = {}", a.batch_size),
            );
        } else if a.buffer_size < self.env.num_envs {
            // One vector step writes a transition per instance into the ring at once.
            v.fail(
                "sac.buffer_size",
                a.buffer_size,
                format!(
                    "at least env.num_envs = {} (one step of every instance must fit the replay \
                     ring)",
                    self.env.num_envs
                ),
            );
        }

        if !(a.log_std_min.is_finite()
            && a.log_std_max.is_finite()
            && a.log_std_min < a.log_std_max)
        {
            v.fail(
                "sac.log_std_min",
                a.log_std_min,
                format!("finite and less than sac.log_std_max = {}", a.log_std_max),
            );
        }
        v.positive("sac.distance_scale", a.distance_scale);

        v.non_negative("env.start_noise", self.env.start_noise);
    }

    /// P-SAC's pre-fill and pre-training.
    fn validate_psac(&self, v: &mut Validator) {
        let p = &self.psac;
        v.at_least("psac.plans", p.plans, 1);
        v.non_negative("psac.plan_margin", p.plan_margin);
        if !(p.demo_action_max > 0.0 && p.demo_action_max <= 1.0) {
            v.fail("psac.demo_action_max", p.demo_action_max, "in (0, 1]");
        }
        v.non_negative("psac.perturb_scale", p.perturb_scale);
        if v.d1_share("psac.demo_ratio", p.demo_ratio, p.keep_dataset)
            && p.demo_ratio > 0.0
            && self.demo_rows() == 0
        {
            v.fail(
                "psac.demo_ratio",
                p.demo_ratio,
                format!(
                    "0, or large enough that demo_ratio · sac.batch_size = {} rounds to at least one row",
                    p.demo_ratio * self.sac.batch_size as f64
                ),
            );
        }
        v.non_negative("psac.bc_weight", p.bc_weight);
        if (p.bc_weight > 0.0 || p.pretrain_bc || p.mc_floor) && p.demo_ratio == 0.0 {
            v.fail(
                "psac.demo_ratio",
                p.demo_ratio,
                "> 0 when psac.bc_weight > 0, psac.pretrain_bc or psac.mc_floor (they act on a minibatch's D1 rows)",
            );
        }
        v.non_negative("psac.pretrain_alpha", p.pretrain_alpha);
        v.d1_share("psac.demo_reset", p.demo_reset, p.keep_dataset);
        if p.demo_reset > 0.0 {
            v.at_least("psac.demo_reset_steps", p.demo_reset_steps, 1);
        }
    }

    /// The training loop and the run.
    fn validate_train(&self, v: &mut Validator) {
        let t = &self.train;
        v.at_least("train.checkpoint_every", t.checkpoint_every, 1);
        v.at_least("train.eval_episodes", t.eval_episodes, 1);

        if self.run.out_dir.as_os_str().is_empty() {
            v.fail("run.out_dir", "\"\"", "a directory path");
        }
        v.at_least("run.env_steps", self.run.env_steps, 1);
        v.at_least("run.epoch_env_steps", self.run.epoch_env_steps, 1);
        v.at_most(
            "run.threads",
            self.run.threads,
            MAX_THREADS as u64,
            "0 = every core",
        );
    }

    /// Refuses a config whose [`Config::memory_estimate_for`] one learner exceeds the memory
    /// `available` (none: the machine does not say, nothing is checked).
    fn validate_memory(&self, v: &mut Validator, available: Option<Available>) {
        if let Some(m) = available.as_ref().and_then(|a| self.memory_problem(1, a)) {
            v.errors.push(m);
        }
        let eval = self.eval_bytes(self.train.eval_episodes);
        let what = format!("train.eval_episodes = {}", self.train.eval_episodes);
        if let Some(m) = available.and_then(|a| super::memory::memory_problem(&what, eval, &a)) {
            v.errors.push(m);
        }
    }

    /// The start and goal must be collision-free: a planner must never "solve" a scenario whose
    /// ends already touch a wire (SPEC §2 [choice]).
    fn validate_clearance(&self, v: &mut Validator) {
        let robot = self.robot_model();
        let wires = self.wires();
        for (name, q) in [
            ("scenario.start", &self.scenario.start),
            ("scenario.goal", &self.scenario.goal),
        ] {
            let q: [f64; JOINTS] = q.as_slice().try_into().expect("validated length");
            let c = model::link_clearance(
                &robot.joint_points(&q),
                &wires,
                self.robot.link_radius,
                self.scenario.safety_margin,
            );
            for i in 0..JOINTS {
                if c.margin[i] < 0.0 {
                    let w = c.nearest_wire[i].expect("a negative margin has a wire");
                    let threshold =
                        self.robot.link_radius + wires[w].radius + self.scenario.safety_margin;
                    v.errors.push(InputError::about(
                        name,
                        format!(
                            "link {} is too close to scenario.wires[{w}]: distance {:.2} < \
                         threshold {:.2} cm (r_L {} + r_O {} + r_safe {}); choose a collision-free \
                         {name} or smaller radii",
                            i + 1,
                            c.margin[i] + threshold,
                            threshold,
                            self.robot.link_radius,
                            wires[w].radius,
                            self.scenario.safety_margin,
                        ),
                    ));
                }
            }
        }
    }
}

impl Config {
    fn validate_planner(&self, v: &mut Validator) {
        let p = &self.planner;
        if v.positive("planner.joint_step", p.joint_step) && p.joint_step > 1.0 {
            v.fail("planner.joint_step", p.joint_step, "at most 1 rad");
        }
        for (field, limits) in [
            ("planner.max_velocity", &p.max_velocity),
            ("planner.max_acceleration", &p.max_acceleration),
        ] {
            if v.joint_vec(field, limits) {
                for (i, &x) in limits.iter().enumerate() {
                    v.positive(&format!("{field}[{i}]"), x);
                }
            }
        }
        v.non_negative("planner.clearance", p.clearance);
        if v.positive("planner.min_step", p.min_step) && p.min_step > 0.01 {
            v.fail("planner.min_step", p.min_step, "at most 0.01 rad");
        }
        v.at_least("planner.check_every", p.check_every, 1);
    }
}
