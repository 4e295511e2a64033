//! Running a sweep: one trial alone ([`run_trial`], `psac sweep run --trial I`), a batch of
//! compatible trials as one batched run (its members' metrics, checkpoints and results
//! written out per trial), and the whole sweep ([`sweep`]: plan, every unfinished batch,
//! collect).

use super::file::value_text;
use super::plan::{batch_dir, load_manifest, plan, planned_config, Manifest, Trial};
use super::results::{collect, read_result, result_of, write_result, Status, TrialResult};
use super::{invalid, io};
use crate::config::Config;
use crate::gpu::device::Backend;
use crate::psac::open_run;
use crate::run::Run;
use crate::sac::config::member;
use crate::train::metrics::{read_rows, write_atomic, EpochRow, MetricsLog};
use crate::train::Trainer;
use crate::train::{stop_asked, TrainError};
use std::path::Path;

/// Progress lines.
pub type Log<'a> = &'a dyn Fn(&str);

/// `psac sweep run --trial I`: trial `index` alone (a plain one-learner run in its directory;
/// resumed when it has a checkpoint, skipped when it has a result).
pub fn run_trial(
    out: &Path,
    index: usize,
    backend: &Backend,
    log: Log,
) -> Result<TrialResult, TrainError> {
    let manifest = load_manifest(out)?;
    let n = manifest.trials.len();
    let t = manifest.trials.get(index).ok_or_else(|| {
        invalid(
            format!("--trial {index}"),
            format!(
                "the sweep in {} has {n} trials (0..={})",
                out.display(),
                n.saturating_sub(1)
            ),
        )
    })?;
    // The trial is ours (a batch or another `sweep run` may hold it) before it is looked at.
    let _lock = crate::train::lock::acquire(&out.join(&t.dir))?;
    if let Some(r) = read_result(out, t)? {
        log(&format!("trial {index}: already finished ({:?})", r.status));
        return Ok(r);
    }
    let config = planned_config(out, t)?;
    let dir = config.run.out_dir.clone();
    let resume = dir.join("checkpoint.bin").is_file();
    let run = Run::resolve(config.clone())?;
    let members = vec![run.member.clone()];
    let mut trainer = open_run(run, members, backend, resume)?;
    log(&format!(
        "trial {index}: {} on {}{}",
        dir.display(),
        trainer.env.backend(),
        if resume { " (resumed)" } else { "" }
    ));
    let budget = config.run.env_steps;
    let outcome = trainer.run(|r| {
        log(&format!(
            "trial {index}: epoch {} env steps {}/{budget} AvgEpRet {}",
            r.epoch,
            r.env_steps,
            r.avg_ep_ret.map_or("-".into(), |v| format!("{v:.2}"))
        ))
    });
    let (status, message) = match outcome {
        Ok(_) => (Status::Done, None),
        Err(e @ TrainError::NonFinite { .. }) => (Status::Nonfinite, Some(e.to_string())),
        Err(e) => return Err(e),
    };
    let rows = read_rows(&dir).map_err(TrainError::Io)?;
    let r = result_of(&rows, t, status, message, None, 1);
    write_result(out, t, &r, &trainer.adapter)?;
    Ok(r)
}

/// The trials a batch trains: a resumed batch keeps its members (`members_file`); a fresh
/// one trains those of `all` not yet finished (some may have been run alone with `psac sweep
/// run --trial`).
fn batch_trials<'m>(
    out: &Path,
    manifest: &'m Manifest,
    all: &[&'m Trial],
    resume: bool,
    members_file: &Path,
) -> Result<Vec<&'m Trial>, TrainError> {
    Ok(if resume && members_file.is_file() {
        let text = std::fs::read_to_string(members_file).map_err(io(members_file))?;
        let ids: Vec<usize> = serde_json::from_str(&text)
            .map_err(|e| TrainError::Io(format!("{}: {e}", members_file.display())))?;
        ids.iter()
            .map(|&i| {
                manifest.trials.get(i).ok_or_else(|| {
                    TrainError::Io(format!("{}: no trial {i}", members_file.display()))
                })
            })
            .collect::<Result<_, _>>()?
    } else {
        let mut open = Vec::new();
        for t in all {
            if read_result(out, t)?.is_none() {
                open.push(*t);
            }
        }
        open
    })
}

/// Each member's varied keys, for the legends of `psac plot` on the batch directory.
fn member_labels(manifest: &Manifest, trials: &[&Trial]) -> Vec<String> {
    trials
        .iter()
        .map(|t| {
            let mut l: Vec<String> = manifest
                .keys
                .iter()
                .filter_map(|key| Some(format!("{key}={}", value_text(t.params.get(key)?))))
                .collect();
            l.push(format!("seed={}", t.seed));
            l.join(", ")
        })
        .collect()
}

/// A batch that has run (to its budget, or until every member was stopped), whose members
/// are written out as their trials' own runs.
struct RanBatch<'a> {
    /// The sweep directory.
    out: &'a Path,
    /// The batch's directory.
    dir: &'a Path,
    /// Its index in the manifest.
    b: usize,
    /// Its members.
    k: usize,
    /// Its metrics rows, every member's.
    rows: Vec<EpochRow>,
    /// Why the whole run stopped, when every member went non-finite.
    all_stopped: Option<String>,
    log: Log<'a>,
}

impl RanBatch<'_> {
    /// Member `m` written out as trial `t`'s own run: its metrics rows, its checkpoint when
    /// it finished, its best policy, the pre-fill report and its result.
    fn write_member(
        &self,
        trainer: &mut Trainer<'_>,
        m: usize,
        t: &Trial,
    ) -> Result<(), TrainError> {
        let (out, dir) = (self.out, self.dir);
        let tdir = out.join(&t.dir);
        if read_result(out, t)?.is_some() {
            // Finished alone while this batch was stopped: its own files are kept as they are.
            (self.log)(&format!(
                "trial {}: already finished on its own; its files are kept",
                t.index
            ));
            return Ok(());
        }
        let mut own: Vec<EpochRow> = self
            .rows
            .iter()
            .filter(|r| r.member == m)
            .cloned()
            .collect();
        for r in &mut own {
            r.member = 0;
        }
        let (mut metrics, _) = MetricsLog::open(&tdir, 0, 1).map_err(io(&tdir))?;
        for r in &own {
            metrics.append(r).map_err(io(&tdir))?;
        }
        let (status, message) = match (&trainer.stopped[m], &self.all_stopped) {
            (Some(s), _) => (
                Status::Nonfinite,
                Some(format!(
                    "{} became non-finite at gradient step {} (epoch {}); the member was stopped",
                    s.quantity, s.update, s.epoch
                )),
            ),
            (None, Some(e)) => (Status::Nonfinite, Some(e.clone())),
            (None, None) => (Status::Done, None),
        };
        if status == Status::Done {
            trainer.member_checkpoint(m, &tdir)?;
        }
        // Its best policy (train.eval_every), as a one-learner run keeps it.
        let best = trainer.best_policy_path(m);
        if best.is_file() {
            let to = tdir.join("best.safetensors");
            std::fs::copy(&best, &to).map_err(io(&to))?;
        }
        // P-SAC's pre-fill report (the same D1 for every member).
        let psac_json = dir.join("psac.json");
        if psac_json.is_file() {
            std::fs::copy(&psac_json, tdir.join("psac.json")).map_err(io(&psac_json))?;
        }
        let r = result_of(&own, t, status, message, Some(self.b), self.k);
        write_result(out, t, &r, &trainer.adapter)?;
        Ok(())
    }
}

/// Trains batch `b` of the manifest (resuming it if it has a checkpoint) and writes its
/// trials' metrics, checkpoints and results.
fn run_batch(
    out: &Path,
    manifest: &Manifest,
    b: usize,
    backend: &Backend,
    log: Log,
) -> Result<(), TrainError> {
    let all: Vec<&Trial> = manifest.batches[b]
        .iter()
        .map(|&i| &manifest.trials[i])
        .collect();
    // Every trial of the batch is ours for the whole batch: no `sweep run --trial` of the
    // same trial can run beside it.
    let _locks = all
        .iter()
        .map(|t| crate::train::lock::acquire(&out.join(&t.dir)))
        .collect::<Result<Vec<_>, _>>()?;
    let dir = batch_dir(out, b);
    let resume = dir.join("checkpoint.bin").is_file();
    let members_file = dir.join(BATCH_TRIALS);
    let trials = batch_trials(out, manifest, &all, resume, &members_file)?;
    if trials.is_empty() {
        log(&format!("batch {}: every trial already finished", b + 1));
        return Ok(());
    }
    let configs: Vec<Config> = trials
        .iter()
        .map(|t| planned_config(out, t))
        .collect::<Result<_, _>>()?;
    let mut config = configs[0].clone();
    config.run.out_dir = dir.clone();
    let members = configs.iter().map(member).collect();
    // Validation checked one learner; a batch has K of them.
    config.check_members(configs.len())?;
    if !resume && dir.exists() {
        // A batch interrupted before its first checkpoint starts over.
        std::fs::remove_dir_all(&dir).map_err(io(&dir))?;
    }
    let mut trainer = open_run(Run::resolve(config.clone())?, members, backend, resume)?;
    let ids: Vec<usize> = trials.iter().map(|t| t.index).collect();
    write_atomic(&members_file, &serde_json::to_vec(&ids).expect("numbers"))
        .map_err(io(&members_file))?;
    let k = trials.len();
    let labels = member_labels(manifest, &trials);
    let p = dir.join(crate::train::metrics::MEMBER_LABELS);
    write_atomic(&p, &serde_json::to_vec(&labels).expect("strings")).map_err(io(&p))?;
    log(&format!(
        "batch {}/{}: {k} member(s) (trials {}) on {}{}",
        b + 1,
        manifest.batches.len(),
        ids.iter()
            .map(usize::to_string)
            .collect::<Vec<_>>()
            .join(","),
        trainer.env.backend(),
        if resume { ", resumed" } else { "" }
    ));
    let budget = config.run.env_steps;
    let mut last_epoch = 0;
    let outcome = trainer.run(|r| {
        if r.epoch != last_epoch {
            last_epoch = r.epoch;
            log(&format!(
                "batch {}: epoch {} env steps {}/{budget} per member",
                b + 1,
                r.epoch,
                r.env_steps
            ));
        }
    });
    let ran = RanBatch {
        out,
        dir: &dir,
        b,
        k,
        // A failure other than every member stopping ends here, before any file is read.
        all_stopped: match outcome {
            Ok(_) => None,
            Err(e @ TrainError::NonFinite { .. }) => Some(e.to_string()),
            Err(e) => return Err(e),
        },
        rows: read_rows(&dir).map_err(TrainError::Io)?,
        log,
    };
    for (m, t) in trials.iter().enumerate() {
        ran.write_member(&mut trainer, m, t)?;
    }
    // The trials hold everything now; the batch keeps its config and metrics.
    let ckpt = dir.join("checkpoint.bin");
    if ckpt.is_file() {
        std::fs::remove_file(&ckpt).map_err(io(&ckpt))?;
    }
    Ok(())
}

/// `psac sweep`: plan, run every unfinished batch, collect.
pub fn sweep(
    file_path: &Path,
    out: &Path,
    set: &[String],
    backend: &Backend,
    log: Log,
) -> Result<Vec<TrialResult>, TrainError> {
    let _lock = crate::train::lock::acquire(out)?;
    let manifest = plan(file_path, out, set)?;
    log(&format!(
        "sweep: {} trial(s) in {} batched run(s) -> {}",
        manifest.trials.len(),
        manifest.batches.len(),
        out.display()
    ));
    for b in 0..manifest.batches.len() {
        let mut done = true;
        for &i in &manifest.batches[b] {
            done &= read_result(out, &manifest.trials[i])?.is_some();
        }
        if done {
            log(&format!("batch {}: already finished", b + 1));
            continue;
        }
        run_batch(out, &manifest, b, backend, log)?;
        if stop_asked() && b + 1 < manifest.batches.len() {
            return Err(TrainError::Interrupted {
                epoch: 0,
                dir: out.display().to_string(),
            });
        }
    }
    collect(out)
}

/// A batch directory's member trials (a JSON list of trial indices).
const BATCH_TRIALS: &str = "trials.json";
