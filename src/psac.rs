//! P-SAC's model-driven steps (SPEC §7, the paper's Algorithm 2):
//!
//! 1. PSO plans every scenario of the run (one swarm per scenario, all at once);
//! 2. each plan is resampled into waypoints whose per-joint increment never exceeds α_s, and the
//!    environment's own step and reward turn consecutive waypoints into transitions
//!    `(s, a = (q_{k+1} − q_k)/α_s, r, s', terminated)`: the dataset D1, which must reach the
//!    goal collision-free. D1 (kept in a protected region when `psac.keep_dataset`) plus
//!    `psac.random_transitions` random-action transitions fill the replay buffer, and the agent
//!    takes `psac.pretrain_steps` gradient steps on it;
//! 3. online SAC as D-SAC (the trainer), D1 still in the buffer.

use crate::config::Config;
use crate::env::{cpu::CpuEnv, EnvSetup, StepBatch, VecEnv, OBS};
use crate::model::{RewardKind, JOINTS};
use crate::planner::{self, Backend};
use crate::sac::replay::Replay;
use crate::sac::{Batch, Sac, ACT};
use crate::train::tensor_env::{column_tensor, rows_tensor};
use crate::train::{PrefillFn, TrainError};
use burn::tensor::{Distribution, Tensor};
use rand::{Rng, SeedableRng};
use serde::Serialize;
use std::path::Path;

/// Host transitions, one row each.
#[derive(Debug, Clone, Default)]
pub struct HostTransitions {
    /// s.
    pub obs: Vec<[f32; OBS]>,
    /// a.
    pub action: Vec<[f32; JOINTS]>,
    /// r.
    pub reward: Vec<f32>,
    /// s'.
    pub next_obs: Vec<[f32; OBS]>,
    /// terminated.
    pub terminated: Vec<bool>,
}

impl HostTransitions {
    /// Rows.
    pub fn len(&self) -> usize {
        self.obs.len()
    }

    /// No rows.
    pub fn is_empty(&self) -> bool {
        self.obs.is_empty()
    }

    fn push(&mut self, b: &StepBatch, i: usize, obs: &[f32; OBS], action: &[f32; JOINTS]) {
        self.obs.push(*obs);
        self.action.push(*action);
        self.reward.push(b.reward[i]);
        self.next_obs.push(b.next_obs[i]);
        self.terminated.push(b.terminated[i]);
    }

    /// As a `[1, n, ·]` batch on `device`.
    pub fn to_batch(&self, device: &burn::tensor::Device) -> Batch {
        let n = self.len();
        let col = |v: Vec<f32>| column_tensor(v, device).reshape([1, n, 1]);
        Batch {
            obs: rows_tensor(&self.obs, device).reshape([1, n, OBS]),
            action: rows_tensor(&self.action, device).reshape([1, n, ACT]),
            reward: col(self.reward.clone()),
            next_obs: rows_tensor(&self.next_obs, device).reshape([1, n, OBS]),
            terminated: col(self
                .terminated
                .iter()
                .map(|&t| if t { 1.0 } else { 0.0 })
                .collect()),
        }
    }
}

/// One scenario's part of D1.
#[derive(Debug, Clone, Serialize)]
pub struct PlanDataset {
    /// Scenario index.
    pub scenario: usize,
    /// Waypoints (start and goal included).
    pub waypoints: usize,
    /// Transitions it gave.
    pub transitions: usize,
    /// Its return under the env's reward.
    pub ret: f64,
    /// How the replayed plan ended.
    pub outcome: String,
}

/// SPEC §7 step 2 for one scenario: the env's own step and reward on the waypoint actions.
/// The episode limit is lifted (a long plan is not cut off); the replay stops at the first
/// terminal step. Returns the transitions and how the replay ended.
pub fn plan_transitions(
    config: &Config,
    scenario: usize,
    waypoints: &[[f64; JOINTS]],
) -> Result<(HostTransitions, RewardKind), String> {
    let mut setup = EnvSetup::from_config(config, 1)?;
    setup.scenario_of = vec![scenario as u32];
    setup.max_steps = u32::MAX;
    let alpha = setup.step_size;
    let mut env = CpuEnv::new(setup);
    let mut out = HostTransitions::default();
    let mut kind = RewardKind::None;
    for pair in waypoints.windows(2) {
        let obs = env.observations()[0];
        // a = (q_{k+1} − q_k) / α_s, from the env's current q (float64) so errors do not add up.
        let q = env.observations_f64()[0];
        let a: [f32; JOINTS] = std::array::from_fn(|j| ((pair[1][j] - q[j]) / alpha) as f32);
        let b = env.step(&[a]);
        out.push(&b, 0, &obs, &a);
        kind = b.kind[0];
        if b.terminated[0] {
            break;
        }
    }
    Ok((out, kind))
}

/// `n` random-action transitions from the run's scenarios (seeded by run.seed).
pub fn random_transitions(config: &Config, n: usize) -> Result<HostTransitions, String> {
    let envs = config.env.num_envs.min(n.max(1));
    let setup = EnvSetup::from_config(config, envs)?;
    let mut env = CpuEnv::new(setup);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(config.run.seed ^ 0x005E_EDD1);
    let mut out = HostTransitions::default();
    while out.len() < n {
        let obs = env.observations();
        let a: Vec<[f32; JOINTS]> = (0..envs)
            .map(|_| std::array::from_fn(|_| rng.random_range(-1.0f32..=1.0)))
            .collect();
        let b = env.step(&a);
        for i in 0..envs.min(n - out.len()) {
            out.push(&b, i, &obs[i], &a[i]);
        }
    }
    Ok(out)
}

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
    /// |D1|.
    pub dataset: usize,
    /// Random transitions added.
    pub random: usize,
    /// Pre-training gradient steps.
    pub pretrain_steps: usize,
    /// Mean critic loss on D1 before and after pre-training.
    pub d1_q_loss_before: f64,
    /// After.
    pub d1_q_loss_after: f64,
    /// Pre-training wall time (s).
    pub pretrain_wall_s: f64,
}

/// P-SAC's pre-fill: D1 and random transitions, and the pre-training.
pub struct Prefill {
    config: Config,
    d1: HostTransitions,
    random: HostTransitions,
    report: PrefillReport,
}

impl Prefill {
    /// Steps 1–2 up to D1: plans every scenario with PSO on `backend`, replays the plans.
    pub fn plan(config: &Config, backend: &Backend) -> Result<Prefill, String> {
        let report = planner::plan(config, backend, |_| {})?;
        let batch = crate::scenario::scenarios(config)?;
        let mut d1 = HostTransitions::default();
        let mut plans = Vec::new();
        let mut rejected = 0;
        for (p, s) in report.plans.iter().zip(&batch.list) {
            let w = planner::waypoints(&config.fitness_params_for(s), &p.x, config.env.step_size);
            let (t, kind) = plan_transitions(config, p.scenario, &w)?;
            let ok = kind == RewardKind::Success;
            plans.push(PlanDataset {
                scenario: p.scenario,
                waypoints: w.len(),
                transitions: t.len(),
                ret: t.reward.iter().map(|&r| r as f64).sum(),
                outcome: format!("{kind:?}").to_lowercase(),
            });
            if ok {
                for i in 0..t.len() {
                    d1.obs.push(t.obs[i]);
                    d1.action.push(t.action[i]);
                    d1.reward.push(t.reward[i]);
                    d1.next_obs.push(t.next_obs[i]);
                    d1.terminated.push(t.terminated[i]);
                }
            } else {
                rejected += 1;
            }
        }
        if d1.is_empty() {
            return Err(format!(
                "P-SAC: no PSO plan reaches the goal collision-free when replayed in the environment \
                 ({} scenario(s)); see pso.* settings",
                report.plans.len()
            ));
        }
        let random = random_transitions(config, config.psac.random_transitions)?;
        Ok(Prefill {
            report: PrefillReport {
                pso_wall_s: report.wall_s,
                pso_adapter: report.adapter.clone(),
                plans,
                rejected_plans: rejected,
                dataset: d1.len(),
                random: random.len(),
                pretrain_steps: config.psac.pretrain_steps,
                d1_q_loss_before: f64::NAN,
                d1_q_loss_after: f64::NAN,
                pretrain_wall_s: 0.0,
            },
            config: config.clone(),
            d1,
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

/// Mean critic loss (the update's q_loss statistic, no step taken) of `sac` on `data`, with
/// `noise` `[K, n, |A|]` for the target's next actions (averaged over the members).
pub fn critic_loss_on(sac: &Sac, data: &Batch, noise: &Tensor<3>) -> f64 {
    let v: Vec<f32> = sac
        .critic_loss(data, noise.clone())
        .into_data()
        .try_into_vec()
        .expect("float32");
    v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64
}

impl PrefillFn for Prefill {
    fn fill(&mut self, sac: &mut Sac, replay: &mut Replay, dir: &Path) -> Result<(), TrainError> {
        let device = sac.device().clone();
        // Every member of a batched run gets the same D1 (its members share the seed's plan).
        let k = sac.k;
        let each = |b: Batch| b.map(|t| t.clone().repeat_dim(0, k));
        let d1 = each(self.d1.to_batch(&device));
        replay.insert(&d1);
        if self.config.psac.keep_dataset {
            replay.protect_current();
        }
        if !self.random.is_empty() {
            replay.insert(&each(self.random.to_batch(&device)));
        }
        // Pre-training: gradient steps on the filled buffer, seeded apart from the online epochs.
        device.seed(crate::train::epoch_seed(self.config.run.seed, u64::MAX));
        let probe = Tensor::random(
            [k, d1.obs.dims()[1], ACT],
            Distribution::Normal(0.0, 1.0),
            &device,
        );
        self.report.d1_q_loss_before = critic_loss_on(sac, &d1, &probe);
        let start = std::time::Instant::now();
        for _ in 0..self.config.psac.pretrain_steps {
            sac.learn_from(replay);
        }
        self.report.pretrain_wall_s = start.elapsed().as_secs_f64();
        self.report.d1_q_loss_after = critic_loss_on(sac, &d1, &probe);
        let json = serde_json::to_string_pretty(&self.report).expect("plain data");
        std::fs::write(dir.join("psac.json"), json + "\n")
            .map_err(|e| TrainError::Io(format!("{}: {e}", dir.join("psac.json").display())))?;
        Ok(())
    }
}

/// Opens a training run of `config` for `members`: fresh (P-SAC's pre-fill first when it is a
/// P-SAC run, PSO on `pso`) or resumed from its checkpoint.
pub fn open_run<'e>(
    config: &Config,
    members: Vec<crate::sac::Member>,
    train: &crate::train::Backend<'e>,
    pso: &Backend,
    resume: bool,
) -> Result<crate::train::Trainer<'e>, TrainError> {
    let mut prefill = match (config.train.algo, resume) {
        (crate::config::Algo::Psac, false) => {
            Some(Prefill::plan(config, pso).map_err(TrainError::Invalid)?)
        }
        _ => None,
    };
    crate::train::Trainer::open_members(
        config.clone(),
        members,
        train,
        resume,
        prefill
            .as_mut()
            .map(|p| (p.rows(), p as &mut dyn PrefillFn)),
    )
}
