//! The pre-fill: PSO plans every scenario, the plans and their corrective demonstrations
//! become D1, D1 and the random rows fill the replay buffer, and the agent pre-trains on it.

use super::corrective::corrective_demos;
use super::dataset::{
    plan_transitions, random_transitions, returns_to_go, HostTransitions, PlanDataset,
};
use crate::config::PsacConfig;
use crate::env::tensor::column_tensor;
use crate::env::Outcome;
use crate::error::InputError;
use crate::gpu::device::Backend;
use crate::model::JOINTS;
use crate::plan::swarm;
use crate::run::Run;
use crate::sac::config::BC_CLIP;
use crate::sac::replay::Replay;
use crate::sac::{Batch, Guide, Sac, ACT};
use crate::train::{PrefillFn, TrainError};
use burn::tensor::{Distribution, Tensor};
use serde::Serialize;
use std::path::Path;

/// What P-SAC's steps 1–2 produced (written to `DIR/psac.json`).
#[derive(Debug, Clone, Serialize)]
pub struct PrefillReport {
    /// PSO's wall time (s) and where it ran.
    pub pso_wall_s: f64,
    /// The PSO adapter.
    pub pso_adapter: String,
    /// Per scenario.
    pub plans: Vec<PlanDataset>,
    /// Scenarios whose replayed plan did not reach the goal collision-free (left out of D1).
    pub rejected_plans: usize,
    /// Swarms per scenario (psac.plans) and the clearance (cm) their plans keep.
    pub swarms_per_scenario: usize,
    /// The clearance guard the swarms optimised with (cm beyond the collision threshold).
    pub plan_clearance: f64,
    /// D1 rows from the plans themselves.
    pub plan_rows: usize,
    /// Corrective demonstrations tried and kept (ended in success without collision).
    pub corrective_tried: usize,
    /// Kept.
    pub corrective_kept: usize,
    /// Their rows in D1.
    pub corrective_rows: usize,
    /// |D1|.
    pub dataset: usize,
    /// D1 rows in every minibatch (round(psac.demo_ratio · sac.batch_size)).
    pub demo_rows: usize,
    /// Random transitions added.
    pub random: usize,
    /// Pre-training gradient steps.
    pub pretrain_steps: usize,
    /// Env transitions the plans' replays took, every plan (kept in D1 or not).
    pub plan_replay_transitions: usize,
    /// Env transitions the corrective demonstrations took, every one tried (kept or not).
    pub corrective_transitions: usize,
    /// Env transitions the pre-fill took in all: the plans' replays, the corrective
    /// demonstrations and the random transitions.
    pub env_transitions: usize,
    /// Fitness evaluations of the swarms (every particle, every iteration, every plan).
    pub pso_evaluations: u64,
    /// Mean critic loss on D1 before and after pre-training.
    pub d1_q_loss_before: f64,
    /// After.
    pub d1_q_loss_after: f64,
    /// Pre-training wall time (s).
    pub pretrain_wall_s: f64,
}

/// P-SAC's pre-fill: D1 and random transitions, and the pre-training.
pub struct Prefill {
    /// `[psac]`.
    psac: PsacConfig,
    /// run.seed (the pre-training's random stream).
    seed: u64,
    /// Rows of D1 in every minibatch (`psac.demo_ratio`).
    demo_rows: usize,
    d1: HostTransitions,
    /// D1's return-to-go, row by row.
    d1_return: Vec<f32>,
    random: HostTransitions,
    report: PrefillReport,
}

/// Progress of one of P-SAC's pre-fill stages as log lines (`psac::progress`, on stderr like
/// the training's epochs; `RUST_LOG` filters them): at every tenth of a stage that has run for
/// a second or more (and at least every 5 s), with its ETA.
struct Ticker {
    what: &'static str,
    total: usize,
    start: std::time::Instant,
    next: usize,
    last: f64,
}

impl Ticker {
    fn new(what: &'static str, total: usize) -> Ticker {
        Ticker {
            what,
            total,
            start: std::time::Instant::now(),
            next: 1,
            last: 0.0,
        }
    }

    /// `done` of `total` finished.
    fn tick(&mut self, done: usize) {
        if self.total == 0 {
            return;
        }
        let spent = self.start.elapsed().as_secs_f64();
        let tenth = done * 10 >= self.next * self.total;
        // A tenth more done, or 5 s without a word; a stage over within a second needs none.
        if !(tenth || spent - self.last >= 5.0) || spent < 1.0 {
            return;
        }
        while self.next * self.total <= done * 10 {
            self.next += 1;
        }
        self.last = spent;
        let eta = spent * (self.total - done.min(self.total)) as f64 / done.max(1) as f64;
        tracing::info!(
            target: "psac::progress",
            "P-SAC {}: {done}/{}  {:.0}%  {spent:.1} s  ETA {eta:.0} s",
            self.what,
            self.total,
            100.0 * done as f64 / self.total as f64
        );
    }
}

/// Refuses (naming `psac.perturb_count`) one plan's corrective demonstrations when they could
/// not fit beside D1's `d1_rows` rows in the memory this process has left (the machine's, or
/// what `ulimit -v` leaves): the plan's `waypoints` × `psac.perturb_count` demonstrations are
/// held together before they join D1, each at most `env.max_episode_steps` rows, and D1 may be
/// copied once as it grows. Found at run time: a plan's waypoints are known only once PSO has
/// found it.
fn check_demo_memory(run: &Run, d1_rows: usize, waypoints: usize) -> Result<(), InputError> {
    let config = &run.config;
    let Some(available) = crate::config::available_memory() else {
        return Ok(());
    };
    // A row: s and s' (W floats each), a, r, terminated, and its return-to-go.
    let row = 4 * crate::config::replay_row_floats(config.env.observation.width() as u64) + 4;
    let demos = (waypoints as u128)
        * (config.psac.perturb_count as u128)
        * (config.env.max_episode_steps as u128);
    let need = (2 * d1_rows as u128 + demos).saturating_mul(row as u128);
    let need = u64::try_from(need).unwrap_or(u64::MAX);
    let what = format!(
        "psac.perturb_count = {} (a plan of {waypoints} waypoints, env.max_episode_steps = {}, \
         and D1 already at {d1_rows} rows from psac.plans = {} swarm(s) × scenario.count = {})",
        config.psac.perturb_count,
        config.env.max_episode_steps,
        config.psac.plans,
        config.scenario.count
    );
    match crate::config::memory_problem(&what, need, &available) {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

impl Prefill {
    /// Steps 1–2 up to D1: plans every scenario with PSO on `backend` (`psac.plans` swarms
    /// each), replays the plans, and adds the corrective demonstrations around each plan that
    /// reached the goal.
    pub fn plan(run: &Run, backend: &Backend) -> Result<Prefill, InputError> {
        let (config, problem) = (&run.config, &run.problem);
        let p = &config.psac;
        let gamma = config.sac.gamma;
        let mut d1 = HostTransitions::new(config.env.observation.width());
        let mut d1_return = Vec::new();
        let mut plans = Vec::new();
        let mut rejected = 0;
        let mut pso_wall_s = 0.0;
        let mut pso_evaluations = 0u64;
        let mut adapter = String::new();
        let mut accepted: Vec<(usize, Vec<[f64; JOINTS]>)> = Vec::new();
        for i in 0..p.plans {
            if crate::error::stop_asked() {
                break;
            }
            let swarms = run.plan_swarms(i);
            let mut ticker = Ticker::new("PSO planning", swarms.spec.iterations);
            let report = swarm::plan(problem, swarms, backend, |p| ticker.tick(p.iteration))?;
            pso_wall_s += report.wall_s;
            pso_evaluations += report.evaluations;
            adapter = report.adapter.clone();
            for (plan, sc) in report.plans.iter().zip(&problem.scenarios) {
                let step = config.env.step_size * p.demo_action_max;
                let w = swarm::waypoints(&problem.fitness_for(sc), &plan.x, step);
                let (t, outcome) = plan_transitions(run, plan.scenario, &w);
                plans.push(PlanDataset {
                    scenario: plan.scenario,
                    waypoints: w.len(),
                    transitions: t.len(),
                    ret: t.reward.iter().map(|&r| r as f64).sum(),
                    outcome,
                });
                if outcome == Outcome::Success {
                    d1_return.extend(returns_to_go(&t.reward, gamma));
                    d1.extend(&t);
                    accepted.push((plan.scenario, w));
                } else {
                    rejected += 1;
                }
            }
        }
        if d1.is_empty() {
            return Err(InputError::about(
                "P-SAC",
                format!(
                    "no PSO plan reaches the goal collision-free when replayed in the environment \
                     ({} plan(s)); see pso.* and psac.plan_margin",
                    plans.len()
                ),
            ));
        }
        let plan_rows = d1.len();
        let (mut tried, mut kept, mut corrective_transitions) = (0, 0, 0);
        let mut ticker = Ticker::new("corrective demonstrations", accepted.len());
        for (i, (scenario, w)) in accepted.iter().enumerate() {
            ticker.tick(i);
            // Interrupted: the caller discards this pre-fill, so stop making it.
            if crate::error::stop_asked() {
                break;
            }
            check_demo_memory(run, d1.len(), w.len())?;
            let seed = config.run.seed ^ 0xDA27_0000 ^ (i as u64).wrapping_mul(0x9E37_79B9);
            let demos = corrective_demos(run, *scenario, w, p.perturb_count, p.perturb_scale, seed);
            tried += demos.len();
            corrective_transitions += demos.iter().map(|d| d.transitions.len()).sum::<usize>();
            for d in demos.iter().filter(|d| d.outcome == Outcome::Success) {
                kept += 1;
                d1_return.extend(returns_to_go(&d.transitions.reward, gamma));
                d1.extend(&d.transitions);
            }
        }
        ticker.tick(accepted.len());
        let random = random_transitions(run, config.psac.random_transitions);
        let plan_replay_transitions: usize = plans.iter().map(|p| p.transitions).sum();
        Ok(Prefill {
            report: PrefillReport {
                pso_wall_s,
                pso_adapter: adapter,
                plans,
                rejected_plans: rejected,
                swarms_per_scenario: p.plans,
                plan_clearance: config.pso.clearance_guard.max(p.plan_margin),
                plan_rows,
                corrective_tried: tried,
                corrective_kept: kept,
                corrective_rows: d1.len() - plan_rows,
                dataset: d1.len(),
                demo_rows: config.demo_rows(),
                random: random.len(),
                pretrain_steps: config.psac.pretrain_steps,
                plan_replay_transitions,
                corrective_transitions,
                env_transitions: plan_replay_transitions + corrective_transitions + random.len(),
                pso_evaluations,
                d1_q_loss_before: f64::NAN,
                d1_q_loss_after: f64::NAN,
                pretrain_wall_s: 0.0,
            },
            psac: config.psac.clone(),
            seed: config.run.seed,
            demo_rows: config.demo_rows(),
            d1,
            d1_return,
            random,
        })
    }

    /// Rows it adds to the buffer.
    pub fn rows(&self) -> usize {
        self.d1.len() + self.random.len()
    }

    /// D1.
    pub fn dataset(&self) -> &HostTransitions {
        &self.d1
    }

    /// The report so far.
    pub fn report(&self) -> &PrefillReport {
        &self.report
    }
}

/// Rows per pass of [`critic_loss_on`]. One pass over all of D1 would hold the networks'
/// activations for every row at once (about 3 KiB a row): with thousands of scenarios and their
/// corrective demonstrations, millions of rows, which ran a 2-core machine out of memory
/// (4096 scenarios: 4.2 M rows).
pub const LOSS_CHUNK: usize = 65_536;

/// Mean critic loss (the update's q_loss statistic, no step taken) of `sac` on `data`, with
/// `noise` `[K, n, |A|]` for the target's next actions (averaged over the members), in passes
/// of [`LOSS_CHUNK`] rows.
pub fn critic_loss_on(sac: &Sac, data: &Batch, noise: &Tensor<3>) -> f64 {
    critic_loss_chunked(sac, data, noise, LOSS_CHUNK)
}

/// [`critic_loss_on`] in passes of `chunk` rows: each pass's mean weighted by its rows (one
/// pass, the same number, when `chunk` covers `data`).
pub fn critic_loss_chunked(sac: &Sac, data: &Batch, noise: &Tensor<3>, chunk: usize) -> f64 {
    assert!(chunk > 0, "a pass has at least one row");
    let n = data.obs.dims()[1];
    let mean = |b: &Batch, noise: Tensor<3>| {
        let v: Vec<f32> = sac
            .critic_loss(b, noise)
            .into_data()
            .try_into_vec()
            .expect("float32");
        v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64
    };
    if n <= chunk {
        return mean(data, noise.clone());
    }
    let mut total = 0.0;
    for start in (0..n).step_by(chunk) {
        let len = chunk.min(n - start);
        let cut = |t: &Tensor<3>| t.clone().narrow(1, start, len);
        total += mean(&data.map(cut), cut(noise)) * len as f64;
    }
    total / n as f64
}

impl PrefillFn for Prefill {
    fn fill(&mut self, sac: &mut Sac, replay: &mut Replay, dir: &Path) -> Result<(), TrainError> {
        let device = sac.device().clone();
        // Every member of a batched run gets the same D1 (its members share the seed's plan).
        let k = sac.k;
        let each = |b: Batch| b.map(|t| t.clone().repeat_dim(0, k));
        let d1 = each(self.d1.to_batch(&device));
        replay.insert(&d1);
        if self.psac.keep_dataset {
            replay.protect_current();
            let n = self.d1_return.len();
            let g = column_tensor(self.d1_return.clone(), &device).reshape([1, n, 1]);
            replay.demo_return = Some(g.repeat_dim(0, k));
        }
        if !self.random.is_empty() {
            replay.insert(&each(self.random.to_batch(&device)));
        }
        // Pre-training: gradient steps on the filled buffer, seeded apart from the online epochs.
        crate::sac::draw::reseed(&device, crate::train::epoch_seed(self.seed, u64::MAX));
        let probe = crate::sac::draw::random(
            [k, d1.obs.dims()[1], ACT],
            Distribution::Normal(0.0, 1.0),
            &device,
        );
        self.report.d1_q_loss_before = critic_loss_on(sac, &d1, &probe);
        let start = std::time::Instant::now();
        let p = &self.psac;
        if p.pretrain_alpha > 0.0 {
            sac.set_alpha(p.pretrain_alpha);
        }
        let guide = Guide {
            demos: self.demo_rows,
            floor: None,
            bc_weight: if p.pretrain_bc {
                p.bc_weight.max(1.0)
            } else {
                p.bc_weight
            },
            // The critics are not fitted yet: clone every D1 row.
            q_filter: false,
            bc_clip: BC_CLIP,
            bc_only: p.pretrain_bc,
            freeze_alpha: p.pretrain_alpha > 0.0,
        };
        let mut ticker = Ticker::new("pre-training", p.pretrain_steps);
        for step in 0..p.pretrain_steps {
            ticker.tick(step);
            if crate::error::stop_asked() {
                return Err(TrainError::PrefillInterrupted {
                    stage: "pre-training",
                    dir: dir.display().to_string(),
                });
            }
            sac.learn_guided(replay, guide.clone(), p.mc_floor);
        }
        ticker.tick(p.pretrain_steps);
        if p.pretrain_bc && p.actor_adam_reset {
            sac.reset_actor_optimiser();
        }
        self.report.pretrain_wall_s = start.elapsed().as_secs_f64();
        self.report.d1_q_loss_after = critic_loss_on(sac, &d1, &probe);
        let json = serde_json::to_string_pretty(&self.report).expect("plain data");
        crate::files::write_atomic(&dir.join("psac.json"), (json + "\n").as_bytes())
            .map_err(|e| TrainError::Io(format!("{}: {e}", dir.join("psac.json").display())))?;
        Ok(())
    }
}

/// Opens a training run of `run` for `members`: fresh (P-SAC's pre-fill first when it is a
/// P-SAC run, PSO on `backend` too) or resumed from its checkpoint.
pub fn open_run<'e>(
    run: Run,
    members: Vec<crate::sac::Member>,
    backend: &'e Backend,
    resume: bool,
) -> Result<crate::train::Trainer<'e>, TrainError> {
    let mut prefill = match (run.config.train.algo, resume) {
        (crate::config::Algo::Psac, false) => {
            let planned = Prefill::plan(&run, backend);
            // A stop ends the swarm early: whatever it left is not a pre-fill.
            if crate::error::stop_asked() {
                return Err(TrainError::PrefillInterrupted {
                    stage: "PSO planning",
                    dir: run.config.run.out_dir.display().to_string(),
                });
            }
            Some(planned?)
        }
        _ => None,
    };
    crate::train::Trainer::open_members(
        run,
        members,
        backend,
        resume,
        prefill
            .as_mut()
            .map(|p| (p.rows(), p as &mut dyn PrefillFn)),
    )
}
