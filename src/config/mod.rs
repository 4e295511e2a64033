//! Typed run configuration: one TOML section per struct, defaults in one place.
//!
//! Each `Default` impl in `sections.rs` is the paper scenario (SPEC §1–7 with its \[choice\]
//! values), and `configs/paper.toml` spells the same values out (a test keeps them equal). A
//! config is loaded as TOML, `--set section.key=value` overrides are applied to the TOML tree
//! (`overrides.rs`), the tree is deserialized with `deny_unknown_fields` (errors name the key
//! path), and [`Config::validate`] (`validate.rs`, `ranges.rs`) checks every value, naming the
//! field, the value and what is allowed: ranges, the ranges of the integer types the engine later
//! narrows a value to (no silent wrap-around), and the run's estimated memory against what the
//! machine offers ([`Config::memory_estimate_for`], `memory.rs`). `derived.rs` turns a validated
//! config into the model's parameters.

mod derived;
mod error;
mod learning;
mod memory;
mod overrides;
mod planner;
mod ranges;
mod sections;
mod validate;
mod validator;

pub use error::ConfigError;
pub use learning::{Algo, PsacConfig, RunConfig, SacConfig, TrainConfig};
pub use memory::{
    available_memory, check_memory, env_instance_bytes, format_bytes, memory_problem,
    replay_row_floats, Available, MemoryEstimate, PARTICLE_BYTES, SCENARIO_BYTES,
    UPDATE_ACTIVATION_COPIES, WIRE_BYTES,
};
pub use overrides::apply_override;
pub use planner::{PlanMethod, PlannerConfig};
pub use sections::{
    CpuEngine, Distribution, EnvConfig, PsoConfig, RandomScenarioConfig, RobotConfig,
    ScenarioConfig, Shield, StartGoal, TrajectoryConfig, WireConfig,
};
pub use validate::MAX_THREADS;

use overrides::merge;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// A whole run's configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// The arm: DH table, joint limits, link radius.
    pub robot: RobotConfig,
    /// Start, goal and obstacles.
    pub scenario: ScenarioConfig,
    /// The sextic trajectory family PSO searches.
    pub trajectory: TrajectoryConfig,
    /// Particle swarm and its fitness.
    pub pso: PsoConfig,
    /// Environment dynamics and observation.
    pub env: EnvConfig,
    /// The reward's terms.
    pub reward: crate::model::RewardTerms,
    /// Soft actor-critic learner.
    pub sac: SacConfig,
    /// The training loop.
    pub train: TrainConfig,
    /// P-SAC's pre-fill and pre-training (SPEC §7).
    pub psac: PsacConfig,
    /// Seed and output location.
    pub run: RunConfig,
    /// The certified planner (`psac plan`, `psac eval --planner`).
    pub planner: PlannerConfig,
}

impl Config {
    /// Loads `path` (or the built-in paper defaults when `None`), applies `--set` overrides and
    /// validates the result.
    pub fn load(path: Option<&Path>, overrides: &[String]) -> Result<Config, ConfigError> {
        let (text, origin) = match path {
            Some(p) => (
                crate::files::read_text(p, crate::files::TEXT_MAX).map_err(|source| {
                    ConfigError::Io {
                        path: p.to_path_buf(),
                        source,
                    }
                })?,
                p.display().to_string(),
            ),
            None => (String::new(), "built-in defaults".to_string()),
        };
        let config = Self::from_toml_str(&text, &origin, overrides)?;
        config.validate()?;
        Ok(config)
    }

    /// Parses TOML text and applies overrides, without validating values.
    pub fn from_toml_str(
        text: &str,
        origin: &str,
        overrides: &[String],
    ) -> Result<Config, ConfigError> {
        Self::from_layers(&[(text, origin)], origin, overrides)
    }

    /// A config file `overlay` laid over `base` (its keys replace the base's), then the
    /// overrides, validated: a method of `psac compare --method`.
    pub fn from_toml_layers(
        base: &str,
        overlay: &str,
        origin: &str,
        overrides: &[String],
    ) -> Result<Config, ConfigError> {
        let c = Self::from_layers(&[(base, origin), (overlay, origin)], origin, overrides)?;
        c.validate()?;
        Ok(c)
    }

    fn from_layers(
        layers: &[(&str, &str)],
        origin: &str,
        overrides: &[String],
    ) -> Result<Config, ConfigError> {
        // Start from the defaults so that overrides can address any key, even one the file
        // leaves out (`--set scenario.start.0=1.0`); unknown keys survive the merge and are
        // rejected below.
        let mut table = toml::Table::try_from(Config::default()).expect("defaults serialise");
        for (text, from) in layers {
            let file: toml::Table =
                text.parse()
                    .map_err(|e: toml::de::Error| ConfigError::Parse {
                        origin: from.to_string(),
                        message: e.to_string().trim_end().to_string(),
                    })?;
            merge(&mut table, file);
        }
        for arg in overrides {
            apply_override(&mut table, arg)?;
        }
        moved_reward_keys(&table, origin)?;
        let value = toml::Value::Table(table);
        serde_path_to_error::deserialize(value).map_err(|e| {
            let path = e.path().to_string();
            ConfigError::Parse {
                origin: origin.to_string(),
                message: if path == "." {
                    e.into_inner().to_string()
                } else {
                    format!("key `{path}`: {}", e.into_inner())
                },
            }
        })
    }

    /// The resolved config as TOML (what every run saves beside its outputs).
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("a Config always serialises")
    }
}

/// The reward's terms were keys of `[env]` before they were `[reward]`: a config that still
/// sets one there is told where it went (the defaults set none there).
fn moved_reward_keys(table: &toml::Table, origin: &str) -> Result<(), ConfigError> {
    let Some(env) = table.get("env").and_then(toml::Value::as_table) else {
        return Ok(());
    };
    let terms = crate::model::RewardTerms::default();
    match terms.rules().iter().find(|(k, ..)| env.contains_key(*k)) {
        Some((k, ..)) => Err(ConfigError::Parse {
            origin: origin.to_string(),
            message: format!(
                "key `env.{k}`: the reward's terms are in their own table now: write it as \
                 `reward.{k}` (under `[reward]`)"
            ),
        }),
        None => Ok(()),
    }
}
