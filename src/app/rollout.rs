//! `psac rollout`: run a fixed policy in the vectorised environment and count how episodes end.
//!
//! Policies: `random` (uniform actions in [−1, 1]⁶, seeded by run.seed), `straight` (heads for
//! the goal in joint space: `a = clip((q_g − q)/α_s, −1, 1)`), `pso` (replays the PSO plan of
//! each instance's scenario, resampled into waypoints at most α_s apart on every joint).
//!
//! `--trace DIR` writes every step as NumPy `.npy` files ([`Trace`]), streamed as it runs:
//! what the Python front's tests replay bit for bit.

use psac::env::drive::{drive, Observed};
use psac::env::{EnvSetup, Outcome, VecEnv};
use psac::model::JOINTS;
use rand::{Rng, SeedableRng};
use serde::Serialize;
use std::collections::HashMap;
use std::ops::ControlFlow;
use std::time::Instant;

/// A fixed policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Policy {
    /// Uniform random actions.
    Random,
    /// Straight to the goal in joint space.
    Straight,
    /// Replay the PSO plan.
    Pso,
}

/// How the episodes of a rollout ended.
#[derive(Debug, Clone, Serialize)]
pub struct RolloutReport {
    /// Where the environment ran.
    pub backend: String,
    /// The policy.
    pub policy: Policy,
    /// Instances.
    pub envs: usize,
    /// Vector steps.
    pub steps: usize,
    /// Episodes that ended.
    pub episodes: usize,
    /// Fraction that reached the goal.
    pub success_rate: f64,
    /// Fraction that hit a wire.
    pub collision_rate: f64,
    /// Fraction that left the joint range.
    pub out_of_range_rate: f64,
    /// Fraction that hit the time limit.
    pub timeout_rate: f64,
    /// Mean episode return.
    pub mean_return: f64,
    /// Env steps per second (instances × steps / wall time, policy included).
    pub env_steps_per_s: f64,
}

/// Runs `policy` for `steps` vector steps. `plans[s]` are the waypoints of scenario s (for
/// `Policy::Pso`); `setup` is the env's (the scenario of each instance's first episode, and
/// the ones it moves on to).
pub fn rollout(
    env: &mut dyn VecEnv,
    policy: Policy,
    steps: usize,
    seed: u64,
    plans: &[Vec<[f64; JOINTS]>],
    setup: &EnvSetup,
    mut trace: Option<&mut Trace>,
) -> std::io::Result<RolloutReport> {
    let scenario = std::cell::RefCell::new(setup.scenario_of.clone());
    let n = env.num_envs();
    let step_size = setup.step_size;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut counts: HashMap<Outcome, usize> = HashMap::new();
    let mut returns = 0.0f64;
    let start = Instant::now();
    if let Some(t) = trace.as_deref_mut() {
        t.first(&env.observations())?;
    }
    let mut failed: Option<std::io::Error> = None;
    let mut act = |o: &Observed| -> Vec<[f32; JOINTS]> {
        (0..n)
            .map(|i| match policy {
                Policy::Random => std::array::from_fn(|_| rng.random_range(-1.0..=1.0)),
                Policy::Straight => std::array::from_fn(|j| {
                    ((o.obs[i][2 * JOINTS + j] - o.obs[i][j]) as f64 / step_size).clamp(-1.0, 1.0)
                        as f32
                }),
                Policy::Pso => {
                    let w = &plans[scenario.borrow()[i] as usize];
                    let k = o.episode_steps[i] as usize;
                    if k + 1 < w.len() {
                        std::array::from_fn(|j| ((w[k + 1][j] - w[k][j]) / step_size) as f32)
                    } else {
                        [0.0; JOINTS]
                    }
                }
            })
            .collect()
    };
    drive(
        env,
        steps,
        |_, o| act(o),
        |t| {
            if let Some(tr) = trace.as_deref_mut() {
                if let Err(e) = tr.step(t.actions, t.step) {
                    failed = Some(e);
                    return ControlFlow::Break(());
                }
            }
            let mut scenario = scenario.borrow_mut();
            for (i, e) in t.step.episode.iter().enumerate() {
                if let Some(e) = e {
                    *counts.entry(e.outcome).or_default() += 1;
                    returns += e.ret as f64;
                    scenario[i] = setup.next_scenario(scenario[i]);
                }
            }
            ControlFlow::Continue(())
        },
    );
    if let Some(e) = failed {
        return Err(e);
    }
    let wall = start.elapsed().as_secs_f64();
    let episodes: usize = counts.values().sum();
    let rate = |o: Outcome| counts.get(&o).copied().unwrap_or(0) as f64 / episodes.max(1) as f64;
    Ok(RolloutReport {
        backend: env.backend(),
        policy,
        envs: n,
        steps,
        episodes,
        success_rate: rate(Outcome::Success),
        collision_rate: rate(Outcome::Collision),
        out_of_range_rate: rate(Outcome::OutOfRange),
        timeout_rate: rate(Outcome::Timeout),
        mean_return: returns / episodes.max(1) as f64,
        env_steps_per_s: (n * steps) as f64 / wall,
    })
}

/// A rollout written step by step as NumPy arrays in a directory: `obs0.npy` `[N, w]` (the
/// first observations), and per step `actions.npy` `[S, N, 6]`, `next_obs.npy` `[S, N, w]`
/// (before any auto-reset), `obs.npy` `[S, N, w]` (after it), `reward.npy` `[S, N]`
/// (float32), `terminated.npy` and `truncated.npy` `[S, N]` (bool).
pub struct Trace {
    files: Vec<std::io::BufWriter<std::fs::File>>,
}

/// The `.npy` (version 1.0) header of a C-order array of `descr` values with `shape`.
fn npy_header(descr: &str, shape: &[usize]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(usize::to_string).collect();
    let dims = if dims.len() == 1 {
        format!("{},", dims[0])
    } else {
        dims.join(", ")
    };
    let mut dict = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': ({dims}), }}");
    // Magic (6), version (2), length (2), the dict and its newline: a multiple of 64.
    while (10 + dict.len() + 1) % 64 != 0 {
        dict.push(' ');
    }
    dict.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    out.extend_from_slice(dict.as_bytes());
    out
}

impl Trace {
    /// Creates `dir` (which must not exist) for `steps` steps of `n` instances observing
    /// `width` values.
    pub fn create(
        dir: &std::path::Path,
        steps: usize,
        n: usize,
        width: usize,
    ) -> std::io::Result<Trace> {
        use std::io::Write;
        std::fs::create_dir(dir).map_err(psac::files::named(dir))?;
        let specs: [(&str, &str, Vec<usize>); 7] = [
            ("obs0", "<f4", vec![n, width]),
            ("actions", "<f4", vec![steps, n, JOINTS]),
            ("next_obs", "<f4", vec![steps, n, width]),
            ("obs", "<f4", vec![steps, n, width]),
            ("reward", "<f4", vec![steps, n]),
            ("terminated", "|b1", vec![steps, n]),
            ("truncated", "|b1", vec![steps, n]),
        ];
        let mut files = Vec::new();
        for (name, descr, shape) in specs {
            let path = dir.join(format!("{name}.npy"));
            let file = psac::files::create_new(&path).map_err(psac::files::named(&path))?;
            let mut w = std::io::BufWriter::new(file);
            w.write_all(&npy_header(descr, &shape))?;
            files.push(w);
        }
        Ok(Trace { files })
    }

    fn first(&mut self, obs: &psac::env::Rows<f32>) -> std::io::Result<()> {
        use std::io::Write;
        self.files[0].write_all(bytemuck::cast_slice(obs.as_flat()))
    }

    fn step(&mut self, actions: &[[f32; JOINTS]], s: &psac::env::StepBatch) -> std::io::Result<()> {
        use std::io::Write;
        let f = &mut self.files;
        f[1].write_all(bytemuck::cast_slice(actions))?;
        f[2].write_all(bytemuck::cast_slice(s.next_obs.as_flat()))?;
        f[3].write_all(bytemuck::cast_slice(s.obs.as_flat()))?;
        f[4].write_all(bytemuck::cast_slice(&s.reward))?;
        // A bool is one byte, 0 or 1: NumPy's `|b1`.
        f[5].write_all(bytemuck::cast_slice(&s.terminated))?;
        f[6].write_all(bytemuck::cast_slice(&s.truncated))?;
        Ok(())
    }

    /// Flushes every file.
    pub fn finish(mut self) -> std::io::Result<()> {
        use std::io::Write;
        for f in &mut self.files {
            f.flush()?;
        }
        Ok(())
    }
}

impl RolloutReport {
    /// A short text report.
    pub fn table(&self) -> String {
        format!(
            "rollout: policy {:?}, {} envs × {} steps on {}\n\
             episodes {}: success {:.1}%, collision {:.1}%, out of range {:.1}%, timeout {:.1}%\n\
             mean return {:.3}; {:.3e} env-steps/s\n",
            self.policy,
            self.envs,
            self.steps,
            self.backend,
            self.episodes,
            100.0 * self.success_rate,
            100.0 * self.collision_rate,
            100.0 * self.out_of_range_rate,
            100.0 * self.timeout_rate,
            self.mean_return,
            self.env_steps_per_s
        )
    }
}
