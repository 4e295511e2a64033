//! `psac eval`: the deterministic policy (mean action tanh(μ)) of a checkpoint, one episode
//! per instance (instance i plays scenario i mod scenario.count), on the CPU twin.
//!
//! Path length is Σ_k ‖q_{k+1} − q_k‖₂ (rad, joint space); jerk is the mean over the path of
//! ‖q_{k+3} − 3q_{k+2} + 3q_{k+1} − q_k‖₂² (rad² per step³, the squared third difference).

use super::{checkpoint, TrainError};
use crate::config::Config;
use crate::env::drive::{drive, Observed};
use crate::env::tensor::{obs_tensor, tensor_rows};
use crate::env::{cpu::CpuEnv, Outcome};
use crate::error::InputError;
use crate::model::JOINTS;
use crate::run::Run;
use crate::sac::config::{member, sac_shape};
use crate::sac::Sac;
use burn::tensor::Device;
use serde::Serialize;
use std::io::Write;
use std::ops::ControlFlow;
use std::path::Path;

/// One evaluated episode.
#[derive(Debug, Clone, Serialize)]
pub struct EvalEpisode {
    /// Instance (and scenario index mod count).
    pub instance: usize,
    /// How it ended.
    pub outcome: Outcome,
    /// Its return.
    pub ret: f64,
    /// Steps.
    pub steps: usize,
    /// Joint-space path length (rad).
    pub path_length: f64,
    /// Mean squared third difference of q.
    pub jerk: f64,
}

/// Summary of an evaluation.
#[derive(Debug, Clone, Serialize)]
pub struct EvalReport {
    /// Episodes.
    pub episodes: usize,
    /// Fraction that reached the goal.
    pub success_rate: f64,
    /// Fraction that hit a wire.
    pub collision_rate: f64,
    /// Mean return.
    pub mean_return: f64,
    /// Mean path length over successful episodes (all when none succeeded).
    pub mean_path_length: f64,
    /// Mean jerk over the same episodes.
    pub mean_jerk: f64,
    /// Every episode.
    pub per_episode: Vec<EvalEpisode>,
    /// The joint path of instance 0's episode, start included.
    #[serde(skip)]
    pub path0: Vec<[f64; JOINTS]>,
}

/// Path length and jerk of a joint path (see the module doc).
pub fn path_metrics(q: &[[f64; JOINTS]]) -> (f64, f64) {
    let norm2 = |v: [f64; JOINTS]| v.iter().map(|x| x * x).sum::<f64>();
    let length = q
        .windows(2)
        .map(|w| norm2(std::array::from_fn(|j| w[1][j] - w[0][j])).sqrt())
        .sum();
    let jerks: Vec<f64> = q
        .windows(4)
        .map(|w| {
            norm2(std::array::from_fn(|j| {
                w[3][j] - 3.0 * w[2][j] + 3.0 * w[1][j] - w[0][j]
            }))
        })
        .collect();
    let jerk = if jerks.is_empty() {
        0.0
    } else {
        jerks.iter().sum::<f64>() / jerks.len() as f64
    };
    (length, jerk)
}

/// Runs `episodes` deterministic episodes of `sac` on the problem's scenarios.
pub fn evaluate(run: &Run, sac: &Sac, episodes: usize) -> Result<EvalReport, TrainError> {
    let setup = run.env.clone().with_instances(episodes);
    let device = sac.device().clone();
    let mut env = CpuEnv::new(setup);
    let mut paths: Vec<Vec<[f64; JOINTS]>> = env
        .observations_f64()
        .iter()
        .map(|o| vec![std::array::from_fn(|j| o[j])])
        .collect();
    let mut done: Vec<Option<EvalEpisode>> = vec![None; episodes];
    // The first episode and step whose state or return stopped being finite: an unusable
    // policy (huge weights, a NaN in its metadata), an error rather than a time-out.
    let mut non_finite: Option<(usize, usize)> = None;
    let act = |_: &CpuEnv, o: &Observed| -> Vec<[f32; JOINTS]> {
        let x = obs_tensor(o.obs, &device).reshape([1, episodes, o.obs.width()]);
        tensor_rows(sac.act(x, None).reshape([episodes, JOINTS]))
    };
    drive(&mut env, run.config.env.max_episode_steps, act, |t| {
        let b = t.step;
        for i in 0..episodes {
            if done[i].is_some() {
                continue;
            }
            paths[i].push(std::array::from_fn(|j| b.next_obs[i][j] as f64));
            let finite = b.next_obs[i].iter().all(|v| v.is_finite())
                && b.episode[i].is_none_or(|e| e.ret.is_finite());
            if !finite {
                non_finite = Some((i, paths[i].len() - 1));
                return ControlFlow::Break(());
            }
            if let Some(e) = b.episode[i] {
                let (path_length, jerk) = path_metrics(&paths[i]);
                done[i] = Some(EvalEpisode {
                    instance: i,
                    outcome: e.outcome,
                    ret: e.ret as f64,
                    steps: e.length as usize,
                    path_length,
                    jerk,
                });
            }
        }
        if done.iter().all(Option::is_some) {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    });
    if let Some((i, step)) = non_finite {
        return Err(TrainError::Input(InputError::about(
            "the evaluated policy",
            format!(
                "its state became non-finite at step {step} of episode {i}: its weights or \
                 metadata make it unusable (non-finite actions)"
            ),
        )));
    }
    let per_episode: Vec<EvalEpisode> = done
        .into_iter()
        .map(|e| e.expect("every episode ends by the time limit"))
        .collect();
    Ok(EvalReport::from_episodes(per_episode, paths.swap_remove(0)))
}

impl EvalReport {
    /// Episodes that ended as `outcome`.
    pub fn count_of(&self, outcome: Outcome) -> usize {
        self.per_episode
            .iter()
            .filter(|e| e.outcome == outcome)
            .count()
    }

    /// Mean steps to the goal over the successful episodes (`None` without one).
    pub fn mean_steps_to_goal(&self) -> Option<f64> {
        let ok: Vec<usize> = self
            .per_episode
            .iter()
            .filter(|e| e.outcome == Outcome::Success)
            .map(|e| e.steps)
            .collect();
        (!ok.is_empty()).then(|| ok.iter().sum::<usize>() as f64 / ok.len() as f64)
    }

    /// The summary of `per_episode`; `path0` is the first episode's joint path.
    pub fn from_episodes(per_episode: Vec<EvalEpisode>, path0: Vec<[f64; JOINTS]>) -> EvalReport {
        let n = per_episode.len() as f64;
        let count = |what: Outcome| per_episode.iter().filter(|e| e.outcome == what).count() as f64;
        let succeeded: Vec<&EvalEpisode> = per_episode
            .iter()
            .filter(|e| e.outcome == Outcome::Success)
            .collect();
        let pool: Vec<&EvalEpisode> = if succeeded.is_empty() {
            per_episode.iter().collect()
        } else {
            succeeded
        };
        let mean =
            |f: fn(&EvalEpisode) -> f64| pool.iter().map(|e| f(e)).sum::<f64>() / pool.len() as f64;
        EvalReport {
            episodes: per_episode.len(),
            success_rate: count(Outcome::Success) / n,
            collision_rate: count(Outcome::Collision) / n,
            mean_return: per_episode.iter().map(|e| e.ret).sum::<f64>() / n,
            mean_path_length: mean(|e| e.path_length),
            mean_jerk: mean(|e| e.jerk),
            path0,
            per_episode,
        }
    }
}

/// Loads the policy of run `dir` (its config.toml and checkpoint.bin) on the CPU backend.
pub fn load_policy(dir: &Path, overrides: &[String]) -> Result<(Config, Sac), TrainError> {
    let cfg_path = dir.join("config.toml");
    let config = Config::load(Some(&cfg_path), overrides)?;
    let device = Device::flex();
    let mut sac = Sac::new(sac_shape(&config), vec![member(&config)], &device);
    checkpoint::load(&dir.join("checkpoint.bin"), &mut sac, None, None, &device)?;
    Ok((config, sac))
}

/// Writes `eval.json`, `trajectory.csv` (instance 0), `joints.png`, `motion.png` and
/// `motion.gif` into `out`.
pub fn write_eval(out: &Path, run: &Run, report: &EvalReport, label: &str) -> Result<(), String> {
    let io = |e: std::io::Error| format!("cannot write to {}: {e}", out.display());
    std::fs::create_dir_all(out).map_err(io)?;
    let json = serde_json::to_string_pretty(report).expect("plain data");
    crate::files::write_atomic(&out.join("eval.json"), (json + "\n").as_bytes()).map_err(io)?;
    let (config, problem) = (&run.config, &run.problem);
    let robot = &problem.robot;
    let pts: Vec<[[f64; 3]; JOINTS + 1]> = report
        .path0
        .iter()
        .map(|q| robot.joint_points(q).map(|p| [p.x, p.y, p.z]))
        .collect();
    let alpha = config.env.step_size;
    crate::files::write_with(&out.join("trajectory.csv"), |csv| {
        writeln!(csv, "step,q1,q2,q3,q4,q5,q6,x,y,z")?;
        for (k, q) in report.path0.iter().enumerate() {
            let [x, y, z] = pts[k][JOINTS];
            let qs: Vec<String> = q.iter().map(|v| v.to_string()).collect();
            writeln!(csv, "{k},{},{x},{y},{z}", qs.join(","))?;
        }
        Ok(())
    })
    .map_err(io)?;
    let t: Vec<f64> = (0..report.path0.len()).map(|k| k as f64).collect();
    let e0 = &report.per_episode[0];
    crate::plot::joints_png_over(
        &out.join("joints.png"),
        &format!(
            "{label}, episode 0: {} in {} steps (α_s = {alpha})",
            e0.outcome, e0.steps
        ),
        "env step",
        &t,
        &report.path0,
    )?;
    crate::plot::motion_figures(
        out,
        &format!("{label}, episode 0"),
        &crate::plot::Motion {
            arm: &pts,
            times: &t,
            time_desc: "env step",
            wires: &problem.scenarios[0].wires,
            link_radius: problem.fitness.link_radius,
        },
    )
}
