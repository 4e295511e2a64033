//! Held-out evaluation (`psac eval --scenarios N --scenario-seed S [--pso]`): a policy on N
//! scenarios drawn fresh from the configured distribution with another `scenario.random.seed`
//! than the training one, how its episodes end as rates with 95% intervals, and beside it the
//! swarm planning each of those scenarios (its plan replayed in the env, as `psac compare`
//! does), with the planning time per scenario beside the policy's inference time per episode.
//!
//! The intervals are Wilson score intervals (z = 1.96): unlike the normal approximation they
//! stay inside [0, 1] and are not empty at 0 or N successes.

use psac::config::{Config, Distribution};
use psac::env::Outcome;
use psac::error::InputError;
use psac::plan::swarm::PsoReport;
use psac::run::Run;
use psac::train::eval::{path_metrics, EvalEpisode, EvalReport};
use serde::Serialize;

/// The held-out flags of `psac eval`.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct HeldoutFlags {
    /// Evaluate on N scenarios drawn fresh from the configured distribution (one episode
    /// each), with --scenario-seed as scenario.random.seed.
    #[arg(
        long,
        value_name = "N",
        requires = "scenario_seed",
        conflicts_with = "episodes"
    )]
    pub scenarios: Option<usize>,
    /// The held-out draw's scenario.random.seed (another than the training run's).
    #[arg(long, value_name = "S", requires = "scenarios")]
    pub scenario_seed: Option<u64>,
    /// Also plan every held-out scenario with the swarm (on --device) and replay the plans.
    #[arg(long, requires = "scenario_seed")]
    pub pso: bool,
    /// Judge the certified planner instead: these methods (comma-separated: hybrid, policy,
    /// pso) on every held-out scenario, one plan at a time on the CPU.
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        requires = "scenario_seed",
        conflicts_with = "pso"
    )]
    pub planner: Vec<psac::config::PlanMethod>,
    /// With --planner: OMPL's RRT-Connect (benches/peers/plan_ompl.py) on the same scenarios.
    #[arg(long, requires = "planner")]
    pub peer: bool,
    /// The OMPL peer's time limit per scenario (s).
    #[arg(long, value_name = "S", default_value_t = 1.0, requires = "peer")]
    pub peer_time_limit: f64,
}

/// z of a two-sided 95% interval.
const Z95: f64 = 1.959_963_984_540_054;

/// A rate with its 95% Wilson interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Rate {
    /// Episodes counted.
    pub count: usize,
    /// count / episodes.
    pub rate: f64,
    /// Lower end of the 95% interval.
    pub lo: f64,
    /// Upper end of the 95% interval.
    pub hi: f64,
}

impl Rate {
    /// `k` of `n`, with the Wilson score interval.
    pub fn wilson(k: usize, n: usize) -> Rate {
        assert!(k <= n && n > 0, "a rate needs 0 <= k <= n, n > 0");
        let (kf, nf) = (k as f64, n as f64);
        let p = kf / nf;
        let z2 = Z95 * Z95;
        let centre = (p + z2 / (2.0 * nf)) / (1.0 + z2 / nf);
        let half = Z95 / (1.0 + z2 / nf) * (p * (1.0 - p) / nf + z2 / (4.0 * nf * nf)).sqrt();
        // At k = 0 and k = n the interval ends at 0 and 1 exactly (the float sum may not).
        Rate {
            count: k,
            rate: p,
            lo: if k == 0 {
                0.0
            } else {
                (centre - half).max(0.0)
            },
            hi: if k == n {
                1.0
            } else {
                (centre + half).min(1.0)
            },
        }
    }
}

impl std::fmt::Display for Rate {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{:.1}% [{:.1}, {:.1}]",
            100.0 * self.rate,
            100.0 * self.lo,
            100.0 * self.hi
        )
    }
}

/// How a set of episodes ended.
#[derive(Debug, Clone, Serialize)]
pub struct Outcomes {
    /// Episodes.
    pub episodes: usize,
    /// Reached the goal.
    pub success: Rate,
    /// Hit a wire.
    pub collision: Rate,
    /// Left the joint limits.
    pub out_of_range: Rate,
    /// Ran out of steps.
    pub timeout: Rate,
    /// Mean env steps to the goal over the successful episodes (`None` without one).
    pub mean_steps_to_goal: Option<f64>,
    /// Wall time per episode (s): the batch's time divided by its episodes (for the policy,
    /// inference and env steps; for PSO, the planning time per scenario).
    pub seconds_per_episode: f64,
}

impl Outcomes {
    /// The outcomes of `report`'s episodes, which took `seconds` in all.
    pub fn of(report: &EvalReport, seconds: f64) -> Outcomes {
        let n = report.per_episode.len();
        let rate = |o: Outcome| Rate::wilson(report.count_of(o), n);
        Outcomes {
            episodes: n,
            success: rate(Outcome::Success),
            collision: rate(Outcome::Collision),
            out_of_range: rate(Outcome::OutOfRange),
            timeout: rate(Outcome::Timeout),
            mean_steps_to_goal: report.mean_steps_to_goal(),
            seconds_per_episode: seconds / n as f64,
        }
    }

    /// One line: the four rates and the mean steps to the goal.
    pub fn line(&self) -> String {
        format!(
            "success {}  collision {}  out of range {}  time-out {}  steps to the goal {}  {:.3} ms/episode",
            self.success,
            self.collision,
            self.out_of_range,
            self.timeout,
            self.mean_steps_to_goal
                .map_or("-".to_string(), |s| format!("{s:.1}")),
            1e3 * self.seconds_per_episode
        )
    }
}

/// The whole of `heldout.json`.
#[derive(Debug, Clone, Serialize)]
pub struct HeldoutReport {
    /// scenario.random.seed of the held-out draw.
    pub scenario_seed: u64,
    /// Scenarios drawn (one episode each).
    pub scenarios: usize,
    /// Draws rejected on the way (start or goal touching a wire).
    pub rejections: usize,
    /// The policy's episodes.
    pub policy: Outcomes,
    /// The swarm's plans of the same scenarios, replayed in the env (with `--pso`).
    pub pso: Option<Outcomes>,
}

/// A held-out draw with `seed`, asked for by `flag`, needs a random distribution (a fixed
/// scenario has nothing to hold out) and a seed other than the training draw's.
pub fn check_heldout(config: &Config, flag: &str, seed: u64) -> Result<(), InputError> {
    if config.scenario.distribution != Distribution::Random {
        return Err(InputError::new(
            flag,
            seed,
            "needs scenario.distribution = \"random\" (a fixed scenario has nothing to hold out)",
        ));
    }
    let train = config.scenario.random.seed;
    if seed == train {
        return Err(InputError::new(
            flag,
            seed,
            format!(
                "must differ from the training draw's scenario.random.seed ({train}): a held-out \
                 set comes from a draw the policy was not trained on"
            ),
        ));
    }
    Ok(())
}

/// `config` with `scenarios` scenarios drawn with `seed` (given by `flag`): the held-out set
/// ([`check_heldout`]).
pub fn heldout_config(
    config: &Config,
    flag: &str,
    scenarios: usize,
    seed: u64,
) -> Result<Config, InputError> {
    check_heldout(config, flag, seed)?;
    if scenarios == 0 {
        return Err(InputError::new("--scenarios", 0, "must be at least 1"));
    }
    let mut c = config.clone();
    c.scenario.count = scenarios;
    c.scenario.random.seed = seed;
    Ok(c)
}

/// The swarm's plans in `report` replayed in the env (the first `episodes` scenarios of
/// `problem`), as evaluation episodes: how PSO alone does on those scenarios.
pub fn plan_episodes(run: &Run, report: &PsoReport, episodes: usize) -> EvalReport {
    let problem = &run.problem;
    let mut per = Vec::new();
    let mut paths = Vec::new();
    for (p, sc) in report.plans.iter().zip(&problem.scenarios).take(episodes) {
        let w = psac::plan::swarm::waypoints(&problem.fitness_for(sc), &p.x, run.env.step_size);
        let (t, outcome) = psac::psac::plan_transitions(run, p.scenario, &w);
        let (len, jerk) = path_metrics(&w[..t.len() + 1]);
        per.push(EvalEpisode {
            instance: p.scenario,
            outcome,
            ret: t.reward.iter().map(|&r| r as f64).sum(),
            steps: t.len(),
            path_length: len,
            jerk,
        });
        paths.push(w[..t.len() + 1].to_vec());
    }
    EvalReport::from_episodes(per, paths.swap_remove(0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use psac::problem::Problem;

    #[test]
    fn wilson_intervals_match_their_closed_form_values() {
        // 45 of 50: Wilson's interval is [0.7864, 0.9565] (z = 1.96).
        let r = Rate::wilson(45, 50);
        assert!((r.rate - 0.9).abs() < 1e-12);
        assert!((r.lo - 0.786_4).abs() < 1e-4, "{r:?}");
        assert!((r.hi - 0.956_5).abs() < 1e-4, "{r:?}");
        // At 0 and N the interval is one-sided, not empty.
        let z = Rate::wilson(0, 256);
        assert_eq!(z.lo, 0.0);
        assert!((z.hi - 0.014_8).abs() < 1e-4, "{z:?}");
        let a = Rate::wilson(256, 256);
        assert_eq!(a.hi, 1.0);
        assert!((a.lo - 0.985_2).abs() < 1e-4, "{a:?}");
    }

    #[test]
    fn a_fixed_distribution_has_no_heldout_set() {
        let c = Config::load(None, &[]).unwrap();
        let e = heldout_config(&c, "--scenario-seed", 8, 1).unwrap_err();
        assert_eq!(e.field, "--scenario-seed");
        let r = Config::load(None, &["scenario.distribution=random".into()]).unwrap();
        assert_eq!(
            heldout_config(&r, "--scenario-seed", 0, 1)
                .unwrap_err()
                .field,
            "--scenarios"
        );
        let h = heldout_config(&r, "--scenario-seed", 8, 7).unwrap();
        assert_eq!((h.scenario.count, h.scenario.random.seed), (8, 7));
        // The training draw itself is not held out.
        let t = r.scenario.random.seed;
        let e = heldout_config(&r, "--scenario-seed", 8, t).unwrap_err();
        assert_eq!(e.field, "--scenario-seed");
        assert!(e.to_string().contains("scenario.random.seed"), "{e}");
    }

    #[test]
    fn heldout_scenarios_are_disjoint_from_training_ones_and_fixed_by_their_seed() {
        let sets = ["scenario.distribution=random", "scenario.count=1024"].map(String::from);
        let train = Config::load(None, &sets).unwrap();
        let trained = Problem::resolve(&train).unwrap().scenarios;
        assert_eq!(trained.len(), 1024);
        let held = |seed| {
            Problem::resolve(&heldout_config(&train, "--scenario-seed", 256, seed).unwrap())
                .unwrap()
                .scenarios
        };
        let (a, b) = (held(1), held(1));
        assert_eq!(a, b, "the same seed draws the same held-out set");
        for other in [&trained, &held(2)] {
            for s in &a {
                assert!(
                    other.iter().all(|t| t.start != s.start
                        && t.goal != s.goal
                        && t.wires.iter().all(|w| !s.wires.contains(w))),
                    "a held-out scenario shares its start, goal or a wire with another set"
                );
            }
        }
        // The held-out draw is the training distribution's: the same ranges.
        let spread = train.scenario.random.spread;
        for s in &a {
            for i in 0..psac::model::JOINTS {
                assert!((s.start[i] - train.start()[i]).abs() <= spread);
                assert!((s.goal[i] - train.goal()[i]).abs() <= spread);
            }
        }
    }
}
