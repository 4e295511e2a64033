//! `psac plan`: one scenario in (the config's, or `--start`, `--goal`, `--wires FILE` /
//! `--scenario FILE`), one certified timed plan out as JSON; `psac plan --serve`: one scenario
//! per JSON line on stdin, one plan per line on stdout, flushed per line (a bad line gets
//! `{"error": ...}` and the stream goes on, as `psac model`).
//!
//! A scenario is `{"start": [6], "goal": [6], "wires": [...], "method": "hybrid"}`, every key
//! optional (the config's start, goal and wires, and `planner.method`); a wire is
//! `{"from": [x, y, z], "to": [x, y, z], "radius": r}` (radius optional:
//! `scenario.wire_radius`) or `[[x, y, z], [x, y, z]]`. A plan line is the [`psac::plan::Plan`] with
//! `"planned": true`; a scenario with no certified path gets the [`psac::plan::Unplanned`] with
//! `"planned": false`.

use super::args::{joint_angles, ConfigArgs};
use super::error::Error;
use super::jsonl;
use psac::config::{Config, PlanMethod};
use psac::error::InputError;
use psac::plan::request::{plan_json, serve_line, ScenarioIn};
use psac::plan::Planner;
use serde_json::json;
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

use crate::app::jsonl::MAX_LINE;

/// The flags of `psac plan`.
#[derive(Debug, Clone, clap::Args)]
pub struct PlanFlags {
    /// An exported policy (`psac export`), for the policy and hybrid methods.
    #[arg(long, value_name = "FILE")]
    pub policy: Option<PathBuf>,
    /// hybrid, policy or pso (sets planner.method).
    #[arg(long, value_enum)]
    pub method: Option<PlanMethod>,
    /// Start q1,...,q6 (rad; default scenario.start).
    #[arg(long, value_delimiter = ',', num_args = 1.., allow_negative_numbers = true)]
    pub start: Option<Vec<f64>>,
    /// Goal q1,...,q6 (rad; default scenario.goal).
    #[arg(long, value_delimiter = ',', num_args = 1.., allow_negative_numbers = true)]
    pub goal: Option<Vec<f64>>,
    /// The wires, a JSON array (default scenario.wires).
    #[arg(long, value_name = "FILE.json")]
    pub wires: Option<PathBuf>,
    /// The whole scenario as one JSON object (start, goal, wires).
    #[arg(long, value_name = "FILE.json", conflicts_with_all = ["start", "goal", "wires"])]
    pub scenario: Option<PathBuf>,
    /// Read one scenario per JSON line on stdin, write one plan per line.
    #[arg(long, conflicts_with_all = ["start", "goal", "wires", "scenario"])]
    pub serve: bool,
}

/// Loads the policy file (if any) and the config it plans with: the policy's observation.
pub fn planner_for(config: &Config, policy: Option<&Path>) -> Result<Planner, Error> {
    Ok(psac::plan::request::planner_for(config, policy)?)
}

fn read_json<T: serde::de::DeserializeOwned>(flag: &str, path: &Path) -> Result<T, InputError> {
    let text = psac::files::read_text(path, psac::files::TEXT_MAX)
        .map_err(|e| InputError::about(format!("{flag} {}", path.display()), e.to_string()))?;
    serde_json::from_str(&text)
        .map_err(|e| InputError::about(format!("{flag} {}", path.display()), e.to_string()))
}

/// `psac plan`.
pub fn plan(flags: PlanFlags, args: &ConfigArgs) -> Result<(), Error> {
    let mut config = args.load()?;
    if let Some(m) = flags.method {
        config.planner.method = m;
    }
    let planner = planner_for(&config, flags.policy.as_deref())?;
    if flags.serve {
        let stdin = std::io::stdin();
        return Ok(serve(&planner, stdin.lock(), std::io::stdout().lock())?);
    }
    let input: ScenarioIn = match &flags.scenario {
        Some(path) => read_json("--scenario", path)?,
        None => ScenarioIn {
            start: flags
                .start
                .as_deref()
                .map(|v| joint_angles("--start", v))
                .transpose()?,
            goal: flags
                .goal
                .as_deref()
                .map(|v| joint_angles("--goal", v))
                .transpose()?,
            wires: match &flags.wires {
                Some(path) => Some(read_json("--wires", path)?),
                None => None,
            },
            method: None,
        },
    };
    let (s, method) = input.resolve(planner.config());
    let r = planner.plan(&s, method)?;
    println!(
        "{}",
        serde_json::to_string_pretty(&plan_json(&r)).expect("plain data")
    );
    match r {
        Ok(_) => Ok(()),
        Err(u) => Err(Error::failed(format!(
            "{} (best clearance {})",
            u.reason,
            u.best_clearance
                .map_or("none".to_string(), |c| format!("{c:.3} cm"))
        ))),
    }
}

/// `psac plan --serve` over `input` and `output`: one line out per line in, flushed per line.
pub fn serve(
    planner: &Planner,
    input: impl BufRead,
    mut output: impl Write,
) -> std::io::Result<()> {
    for line in jsonl::lines_bounded(input, MAX_LINE) {
        let value = match line? {
            Ok(text) => serve_line(planner, &text),
            Err(e) => json!({ "error": e }),
        };
        writeln!(output, "{value}")?;
        output.flush()?;
    }
    Ok(())
}
