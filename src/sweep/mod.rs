//! `psac sweep`: hyperparameter sweeps over any config key, trained as batched learners.
//!
//! A sweep file names a base config, the keys to vary (`[grid]`, `[random]` with `samples`, or
//! `[[list]]` points; sections combine as a product) and the `seeds`. Every (point, seed) is a
//! trial with its own fully resolved config. Trials whose configs differ only in what a batched
//! learner holds per member ([`MEMBER_KEYS`] and, for D-SAC, `run.seed`) share one batched run
//! of up to `max_batch` members; the others are queued as further batches.
//!
//! Layout of a sweep directory `DIR`:
//! - `manifest.json`: the trials (index, seed, parameters, directory, batch) and the batches;
//! - `trials/NNNN/config.toml`: each trial's resolved config (a plain `psac train` config);
//! - `trials/NNNN/{metrics.csv,metrics.jsonl,checkpoint.bin,result.json}` once it has run;
//! - `batches/NNN/`: a batched run in progress (its checkpoint is removed once its trials are
//!   written out);
//! - `sweep.csv`, `sweep.png`: the collected results.
//!
//! `psac sweep plan` writes the manifest and the trial configs, `psac sweep run --trial I` runs
//! one trial alone (for Slurm, Kubernetes, Ray ...), `psac sweep collect` merges whatever has
//! finished; `psac sweep` does all three on this machine, batching. Every stage resumes: a
//! finished trial (its `result.json`) is never redone, an interrupted run continues from its
//! checkpoint.
//!
//! The parts: the sweep file and its values (`file.rs`), the plan of trials, batches and trial
//! configs (`plan.rs`), the runs of trials and batches (`run.rs`), their results, CSV, figure
//! and score (`results.rs`), and the command line's side of it (`psac sweep`, in the binary).

mod file;
mod plan;
mod results;
mod run;

pub use file::{Draw, SweepFile};
pub use plan::{load_manifest, plan, Manifest, Trial, MEMBER_KEYS};
pub use results::{
    collect, csv_header, csv_row, result_of, score, sweep_csv, Status, TrialResult, HPARAMS_FILE,
    HPARAMS_METRICS,
};
pub use run::{run_trial, sweep, Log};

use crate::train::TrainError;
use std::path::Path;

/// Bad input about `field` (a sweep file, a sweep directory, a trial).
fn invalid(field: impl Into<String>, rule: impl Into<String>) -> TrainError {
    TrainError::Input(crate::error::InputError::about(field, rule))
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> TrainError + '_ {
    move |e| TrainError::Io(format!("{}: {e}", path.display()))
}
