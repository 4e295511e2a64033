//! Exclusive locks on run directories (a training run, a sweep, a sweep trial): one writer per
//! directory. The lock is the operating system's advisory lock on the directory itself
//! ([`std::fs::File::try_lock`] on its handle), held for as long as the [`RunLock`] lives, so
//! nothing can be deleted to get past it, and a process killed with SIGKILL leaves no stale
//! lock behind: the kernel drops it with the process. `DIR/.psac.lock` holds the holder's pid,
//! for the message another process gets; it is written through a fresh temporary (a link
//! planted there is replaced, not followed) and removed when the lock is released.
//!
//! Within one process, locking a directory it already holds returns the same lock (a sweep
//! that holds a trial directory and then opens the trial's run).

use super::TrainError;
use crate::error::InputError;
use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, Weak};

/// The name of the holder's pid file inside a locked directory.
pub const LOCK_FILE: &str = ".psac.lock";

/// A directory's lock and its pid file, removed when the lock is released.
#[derive(Debug)]
struct Held {
    _dir: File,
    pid_file: PathBuf,
}

impl Drop for Held {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.pid_file);
    }
}

/// A held lock; dropped (its last clone), it is released.
#[derive(Debug, Clone)]
pub struct RunLock {
    _held: Arc<Held>,
}

/// The directories this process holds.
static HELD: Mutex<BTreeMap<PathBuf, Weak<Held>>> = Mutex::new(BTreeMap::new());

/// Locks `dir` (created if missing) for this process, or says which process holds it.
pub fn acquire(dir: &Path) -> Result<RunLock, TrainError> {
    // A directory that cannot be created or written (a file, read-only) is the user's to fix.
    let io = |e: std::io::Error| {
        TrainError::Input(InputError::about(
            dir.display().to_string(),
            format!("cannot be used as a run directory: {e}"),
        ))
    };
    std::fs::create_dir_all(dir).map_err(io)?;
    let key = dir.canonicalize().map_err(io)?;
    let mut held = HELD.lock().unwrap_or_else(|p| p.into_inner());
    if let Some(h) = held.get(&key).and_then(Weak::upgrade) {
        return Ok(RunLock { _held: h });
    }
    let handle = File::open(&key).map_err(io)?;
    let pid_file = key.join(LOCK_FILE);
    match handle.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => {
            let holder = crate::files::read_text(&pid_file, 64)
                .ok()
                .and_then(|t| t.trim().parse::<u32>().ok())
                .map_or("another process".to_string(), |pid| format!("pid {pid}"));
            return Err(TrainError::Input(InputError::about(
                dir.display().to_string(),
                format!(
                    "in use by another psac ({holder}, which holds the directory's lock): wait \
                     for it to finish, stop it, or choose another directory"
                ),
            )));
        }
        Err(std::fs::TryLockError::Error(e)) => return Err(io(e)),
    }
    crate::files::write_atomic(&pid_file, format!("{}\n", std::process::id()).as_bytes())
        .map_err(io)?;
    let h = Arc::new(Held {
        _dir: handle,
        pid_file,
    });
    held.retain(|_, w| w.strong_count() > 0);
    held.insert(key, Arc::downgrade(&h));
    Ok(RunLock { _held: h })
}

/// Takes `dir` for one training run, for as long as the returned lock lives: locks it
/// (created if missing) and checks that it holds no run yet (a fresh run) or a checkpoint to
/// continue (`resume`). `psac train` calls it before P-SAC plans anything; [`super::Trainer::open`]
/// calls it again (the lock is shared within the process).
pub fn claim_run_dir(dir: &Path, resume: bool) -> Result<RunLock, TrainError> {
    // One writer per directory, for the whole run.
    let run_lock = acquire(dir)?;
    let ckpt = dir.join("checkpoint.bin");
    if !resume && ckpt.exists() {
        return Err(InputError::about(
            dir.display().to_string(),
            format!(
                "already holds a run (checkpoint.bin); continue it with `psac train --resume {}` \
                 or choose another --out",
                dir.display()
            ),
        )
        .into());
    }
    if resume && !ckpt.exists() {
        return Err(InputError::new(
            "--resume",
            dir.display(),
            "no checkpoint.bin there (a run writes its first one after \
             train.checkpoint_every epochs)",
        )
        .into());
    }
    Ok(run_lock)
}

/// The files a training run writes besides its checkpoint and config.
const RUN_FILES: [&str; 7] = [
    "metrics.jsonl",
    "metrics.csv",
    "best.safetensors",
    "psac.json",
    "members.json",
    crate::files::provenance::RUN_FILE,
    super::metrics::EPISODES_FILE,
];
/// The directories it writes.
const RUN_DIRS: [&str; 2] = ["tb", "eval"];

/// A fresh run in `dir` (locked, with no checkpoint): an earlier run's files there (a run
/// stopped before its first checkpoint) are refused, naming them, unless `force`, which
/// removes them, so that nothing of the old run is left beside the new one.
pub fn clear_leftovers(dir: &Path, force: bool) -> Result<(), TrainError> {
    let found: Vec<&str> = RUN_FILES
        .iter()
        .chain(&RUN_DIRS)
        .copied()
        .filter(|f| std::fs::symlink_metadata(dir.join(f)).is_ok())
        .collect();
    if found.is_empty() {
        return Ok(());
    }
    if !force {
        return Err(InputError::about(
            dir.display().to_string(),
            format!(
                "holds an earlier run's files ({}) but no checkpoint to resume: choose another \
                 --out, or pass --force to remove them and start afresh",
                found.join(", ")
            ),
        )
        .into());
    }
    for f in found {
        let p = dir.join(f);
        let gone = if RUN_DIRS.contains(&f) {
            std::fs::remove_dir_all(&p)
        } else {
            std::fs::remove_file(&p)
        };
        gone.map_err(|e| {
            TrainError::Input(InputError::about(
                p.display().to_string(),
                format!("cannot be removed for the fresh run: {e}"),
            ))
        })?;
    }
    Ok(())
}

/// Whether `dir` holds a training run: its checkpoint, or files one writes.
pub fn holds_run(dir: &Path) -> bool {
    std::iter::once("checkpoint.bin")
        .chain(RUN_FILES)
        .any(|f| std::fs::symlink_metadata(dir.join(f)).is_ok())
}

/// Refuses `flag` = `dir` as the output directory of a command that is not a training run
/// (`psac pso --out`, `psac eval --out`) when `dir` holds one: its config.toml and the
/// outputs would replace the run's own.
pub fn refuse_run_dir(flag: &str, dir: &Path) -> Result<(), TrainError> {
    if holds_run(dir) {
        return Err(InputError::new(
            flag,
            dir.display(),
            "holds a training run (its checkpoint or metrics): writing there would replace \
             the run's own files; choose another directory",
        )
        .into());
    }
    Ok(())
}

/// Refuses `flag` = `path` when it names one of a training run's own files in a directory
/// holding one (`psac export --out RUN/checkpoint.bin`).
pub fn refuse_run_file(flag: &str, path: &Path) -> Result<(), TrainError> {
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
    let own = ["checkpoint.bin", "config.toml", LOCK_FILE].contains(&name)
        || RUN_FILES.contains(&name)
        || RUN_DIRS.contains(&name);
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if own && holds_run(dir) {
        return Err(InputError::new(
            flag,
            path.display(),
            "is a training run's own file: choose another path",
        )
        .into());
    }
    Ok(())
}
