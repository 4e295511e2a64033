//! The sweep file (TOML) of `psac sweep`: [`SweepFile`], its checks, its parameter points
//! (list × grid × the [`Draw`]s of `[random]`) and how a value is written (`--set`, CSV).

use super::invalid;
use crate::train::TrainError;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A random-search distribution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "snake_case")]
pub enum Draw {
    /// Uniform on [lo, hi).
    Uniform([f64; 2]),
    /// Log-uniform on [lo, hi), 0 < lo.
    LogUniform([f64; 2]),
    /// An integer in [lo, hi], inclusive.
    Int([i64; 2]),
    /// One of the values.
    Choice(Vec<toml::Value>),
}

/// The most trials one sweep may make.
pub const MAX_TRIALS: u64 = 100_000;

fn default_seeds() -> Vec<u64> {
    vec![0]
}

fn default_max_batch() -> usize {
    32
}

/// A sweep file (TOML).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepFile {
    /// Base config, relative to the sweep file (built-in defaults when absent).
    #[serde(default)]
    pub base: Option<PathBuf>,
    /// `section.key=value` overrides applied to the base for every trial.
    #[serde(default)]
    pub set: Vec<String>,
    /// Seeds (`run.seed`): each parameter point runs once per seed.
    #[serde(default = "default_seeds")]
    pub seeds: Vec<u64>,
    /// Most members in one batched run.
    #[serde(default = "default_max_batch")]
    pub max_batch: usize,
    /// Grid search: key → values, every combination.
    #[serde(default)]
    pub grid: BTreeMap<String, Vec<toml::Value>>,
    /// Random search: key → distribution, `samples` draws of all keys.
    #[serde(default)]
    pub random: BTreeMap<String, Draw>,
    /// Random draws (with `[random]`).
    #[serde(default)]
    pub samples: usize,
    /// Seed of the random draws.
    #[serde(default)]
    pub sample_seed: u64,
    /// Explicit points: `[[list]]` tables of `"section.key" = value`.
    #[serde(default)]
    pub list: Vec<BTreeMap<String, toml::Value>>,
}

impl SweepFile {
    /// Reads and checks a sweep file.
    pub fn load(path: &Path) -> Result<SweepFile, TrainError> {
        let text = crate::files::read_text(path, crate::files::TEXT_MAX)
            .map_err(|e| invalid("sweep file", format!("cannot read {}: {e}", path.display())))?;
        let file: SweepFile = toml::from_str(&text)
            .map_err(|e| invalid(path.display().to_string(), e.to_string().trim_end()))?;
        file.check()
            .map_err(|m| invalid(path.display().to_string(), m))?;
        Ok(file)
    }

    fn check(&self) -> Result<(), String> {
        if self.seeds.is_empty() {
            return Err("seeds = []: give at least one seed".into());
        }
        let mut seen = std::collections::BTreeSet::new();
        for s in &self.seeds {
            if !seen.insert(s) {
                return Err(format!("seeds: {s} appears twice (each seed once)"));
            }
        }
        if self.max_batch == 0 {
            return Err("max_batch = 0: must be at least 1".into());
        }
        let mut keys: BTreeMap<String, &str> = BTreeMap::new();
        let mut claim = |k: &'static str, key: &str| -> Result<(), String> {
            if key == "run.seed" {
                return Err(format!(
                    "{k}: `run.seed` is varied with `seeds = [...]`, not as a key"
                ));
            }
            if key == "run.out_dir" {
                return Err(format!(
                    "{k}: `run.out_dir` is set per trial by the sweep (DIR/trials/NNNN)"
                ));
            }
            if key.chars().any(char::is_control) {
                return Err(format!(
                    "{k}: key {key:?} holds a control character (a line break?): keys are \
                     section.key on one line"
                ));
            }
            if key.split('.').count() < 2 || key.split('.').any(str::is_empty) {
                return Err(format!(
                    "{k}: key `{key}` must be section.key (for example sac.actor_lr)"
                ));
            }
            match keys.get(key) {
                Some(other) if *other != k => Err(format!(
                    "key `{key}` is varied in both [{other}] and [{k}]: vary it in one"
                )),
                _ => {
                    keys.insert(key.to_string(), k);
                    Ok(())
                }
            }
        };
        for (key, values) in &self.grid {
            claim("grid", key)?;
            if values.is_empty() {
                return Err(format!("grid.\"{key}\" = []: give at least one value"));
            }
        }
        for (key, d) in &self.random {
            claim("random", key)?;
            match d {
                Draw::Uniform([lo, hi])
                    if !(lo.is_finite() && hi.is_finite() && lo < hi && (hi - lo).is_finite()) =>
                {
                    return Err(format!(
                        "random.\"{key}\".uniform = [{lo:e}, {hi:e}]: needs finite lo < hi, \
                         hi − lo finite too (at most {:e})",
                        f64::MAX
                    ))
                }
                Draw::LogUniform([lo, hi]) if !(*lo > 0.0 && hi.is_finite() && lo < hi) => {
                    return Err(format!(
                        "random.\"{key}\".log_uniform = [{lo}, {hi}]: needs 0 < lo < hi"
                    ))
                }
                Draw::Int([lo, hi]) if lo > hi => {
                    return Err(format!(
                        "random.\"{key}\".int = [{lo}, {hi}]: needs lo ≤ hi"
                    ))
                }
                Draw::Choice(v) if v.is_empty() => {
                    return Err(format!(
                        "random.\"{key}\".choice = []: give at least one value"
                    ))
                }
                _ => {}
            }
        }
        if !self.random.is_empty() && self.samples == 0 {
            return Err("[random] needs samples = N (N ≥ 1 draws)".into());
        }
        if self.random.is_empty() && self.samples > 0 {
            return Err(format!(
                "samples = {}: there is no [random] section to draw from",
                self.samples
            ));
        }
        for (i, point) in self.list.iter().enumerate() {
            if point.is_empty() {
                return Err(format!("list[{i}] is empty: give at least one key"));
            }
            for key in point.keys() {
                claim("list", key)?;
            }
        }
        let trials = self.trial_count();
        if trials > MAX_TRIALS as u128 {
            return Err(format!(
                "{trials} trials ([[list]] points × [grid] values × samples × seeds): at most \
                 {MAX_TRIALS} in one sweep (each trial is a training run); split it"
            ));
        }
        Ok(())
    }

    /// The trials the sweep makes (saturating): list points × grid values × draws × seeds.
    pub fn trial_count(&self) -> u128 {
        let grid = self
            .grid
            .values()
            .fold(1u128, |n, v| n.saturating_mul(v.len() as u128));
        let draws = if self.random.is_empty() {
            1
        } else {
            self.samples as u128
        };
        (self.list.len().max(1) as u128)
            .saturating_mul(grid)
            .saturating_mul(draws)
            .saturating_mul(self.seeds.len() as u128)
    }

    /// The parameter points, in trial order (list × grid × random draws).
    pub fn points(&self) -> Vec<BTreeMap<String, toml::Value>> {
        let mut points = vec![BTreeMap::new()];
        if !self.list.is_empty() {
            points = points
                .iter()
                .flat_map(|p| {
                    self.list.iter().map(move |l| {
                        let mut q = p.clone();
                        q.extend(l.clone());
                        q
                    })
                })
                .collect();
        }
        for (key, values) in &self.grid {
            points = points
                .iter()
                .flat_map(|p| {
                    values.iter().map(move |v| {
                        let mut q = p.clone();
                        q.insert(key.clone(), v.clone());
                        q
                    })
                })
                .collect();
        }
        if !self.random.is_empty() {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(self.sample_seed);
            let draws: Vec<BTreeMap<String, toml::Value>> = (0..self.samples)
                .map(|_| {
                    self.random
                        .iter()
                        .map(|(k, d)| (k.clone(), draw(d, &mut rng)))
                        .collect()
                })
                .collect();
            points = points
                .iter()
                .flat_map(|p| {
                    draws.iter().map(move |d| {
                        let mut q = p.clone();
                        q.extend(d.clone());
                        q
                    })
                })
                .collect();
        }
        points
    }

    /// The varied keys, sorted.
    pub fn keys(&self) -> Vec<String> {
        let mut k: Vec<String> = self
            .grid
            .keys()
            .chain(self.random.keys())
            .chain(self.list.iter().flat_map(|l| l.keys()))
            .cloned()
            .collect();
        k.sort();
        k.dedup();
        k
    }
}

fn draw(d: &Draw, rng: &mut impl Rng) -> toml::Value {
    match d {
        Draw::Uniform([lo, hi]) => toml::Value::Float(rng.random_range(*lo..*hi)),
        Draw::LogUniform([lo, hi]) => toml::Value::Float(rng.random_range(lo.ln()..hi.ln()).exp()),
        Draw::Int([lo, hi]) => toml::Value::Integer(rng.random_range(*lo..=*hi)),
        Draw::Choice(v) => v[rng.random_range(0..v.len())].clone(),
    }
}

/// A value as a `--set` right-hand side / a CSV cell.
pub(super) fn value_text(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}
