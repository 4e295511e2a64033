//! Exclusive locks on run directories (a training run, a sweep, a sweep trial): one writer per
//! directory. The lock is the operating system's advisory lock on `DIR/.psac.lock`
//! ([`std::fs::File::try_lock`]), held for as long as the [`RunLock`] lives, so a process
//! killed with SIGKILL leaves no stale lock behind: the kernel drops it with the process. The
//! file holds the holder's pid, for the message another process gets.
//!
//! Within one process, locking a directory it already holds returns the same lock (a sweep
//! that holds a trial directory and then opens the trial's run).

use super::TrainError;
use crate::error::InputError;
use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, Weak};

/// The lock file's name inside a locked directory.
pub const LOCK_FILE: &str = ".psac.lock";

/// A held lock; dropped, it is released.
#[derive(Debug, Clone)]
pub struct RunLock {
    _file: Arc<File>,
}

/// The directories this process holds.
static HELD: Mutex<BTreeMap<PathBuf, Weak<File>>> = Mutex::new(BTreeMap::new());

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
    if let Some(file) = held.get(&key).and_then(Weak::upgrade) {
        return Ok(RunLock { _file: file });
    }
    let path = dir.join(LOCK_FILE);
    let mut file = OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&path)
        .map_err(io)?;
    match file.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => {
            let mut text = String::new();
            let _ = file.read_to_string(&mut text);
            let holder = match text.trim().parse::<u32>() {
                Ok(pid) => format!("pid {pid}"),
                Err(_) => "another process".to_string(),
            };
            return Err(TrainError::Input(InputError::about(
                dir.display().to_string(),
                format!(
                    "in use by another psac ({holder}, lock {}): wait for it to finish, stop it, \
                     or choose another directory",
                    path.display()
                ),
            )));
        }
        Err(std::fs::TryLockError::Error(e)) => return Err(io(e)),
    }
    file.set_len(0).map_err(io)?;
    file.rewind().map_err(io)?;
    writeln!(file, "{}", std::process::id()).map_err(io)?;
    let file = Arc::new(file);
    held.retain(|_, w| w.strong_count() > 0);
    held.insert(key, Arc::downgrade(&file));
    Ok(RunLock { _file: file })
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
