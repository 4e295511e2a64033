//! The application layer: the `psac` commands' bodies and what only they use, above the
//! engine's core (`model`, `config`, `gpu`, `kernels`, `env`, `pso`, `sac`, `train`, `psac`):
//!
//! - [`args`]: the arguments the bodies take (the config, the device, the sweep stages, the
//!   bench parts), declared once and flattened by every command of [`crate::app::cli`];
//! - [`error`]: what a command returns, and the one mapping of failures to exit codes;
//! - [`check`]: `psac check`, `psac fk` and `psac model`;
//! - [`jsonl`]: the JSON-lines interface of `psac model`;
//! - [`pso`], [`rollout`]: `psac pso` and `psac rollout` (fixed policies in the env);
//! - [`train`]: `psac train`, `psac eval`, `psac export` and `psac plot`;
//! - [`heldout`]: `psac eval --scenarios N --scenario-seed S`, a policy (and PSO) on fresh
//!   scenarios, rates with 95% intervals;
//! - [`compare`]: `psac compare`, PSO vs D-SAC vs P-SAC over seeds;
//! - [`sweep`]: `psac sweep`, hyperparameter sweeps as batched learners;
//! - [`bench`](mod@bench): `psac bench`, throughput beside the CPU baselines;
//! - [`threads`]: `run.threads`, the CPU threads a command uses.
//!
//! The command line itself (the commands, their flags, the dispatch) is [`crate::app::cli`], the
//! one module above this one; exit codes are decided by [`crate::app::error::Error::exit_code`].

pub mod args;
pub mod bench;
pub mod check;
pub mod cli;
pub mod compare;
pub mod error;
pub mod heldout;
pub mod jsonl;
pub mod plan;
pub mod plan_eval;
pub mod pso;
pub mod rollout;
pub mod sweep;
pub mod train;

/// A progress bar on stderr (hidden when stderr is not a terminal): `what`, the bar, the count
/// and a short message, within 80 columns for messages of up to [`BAR_MESSAGE`] characters
/// (the caller's message carries the ETA, once there is one).
fn progress_bar(len: u64, what: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(len);
    bar.set_style(
        indicatif::ProgressStyle::with_template(&format!(
            "{what} {{bar:12}} {{pos}}/{{len}} {{msg}}"
        ))
        .expect("valid template"),
    );
    bar
}

/// The longest message `progress_bar` keeps within 80 columns (with a 5-letter `what` and
/// counts of up to 7 digits).
pub const BAR_MESSAGE: usize = 80 - (5 + 1 + 12 + 1 + 15 + 1);

/// Prints a report as pretty JSON or as its text table.
fn emit(json: bool, report: &impl serde::Serialize, table: String) {
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(report).expect("plain data")
        );
    } else {
        print!("{table}");
    }
}
