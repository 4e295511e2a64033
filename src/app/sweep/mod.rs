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

pub mod command;

use crate::config::{Algo, Config, SacConfig};
use crate::planner;
use crate::psac::open_run;
use crate::train::metrics::{
    final_avg_ep_ret, read_rows, steps_to, write_atomic, EpochRow, MetricsLog,
};
use crate::train::{member, Backend, TrainError, STOP};
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;

/// Config keys a batched learner holds per member: trials that differ only in these (and the
/// seed, for D-SAC) train together.
pub const MEMBER_KEYS: [&str; 7] = [
    "sac.gamma",
    "sac.tau",
    "sac.actor_lr",
    "sac.critic_lr",
    "sac.alpha_lr",
    "sac.initial_alpha",
    "sac.target_entropy",
];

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

/// One trial of a sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trial {
    /// Index (0-based): `psac sweep run --trial I`.
    pub index: usize,
    /// Its `run.seed`.
    pub seed: u64,
    /// The varied keys' values.
    pub params: BTreeMap<String, toml::Value>,
    /// Its directory, relative to the sweep directory.
    pub dir: String,
    /// The batched run it belongs to in `psac sweep`.
    pub batch: usize,
}

/// `DIR/manifest.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// The sweep file as given.
    pub sweep_file: String,
    /// The varied keys, in CSV column order.
    pub keys: Vec<String>,
    /// Every trial.
    pub trials: Vec<Trial>,
    /// Trial indices of each batched run.
    pub batches: Vec<Vec<usize>>,
}

/// How a trial ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    /// It trained to its budget.
    Done,
    /// Its loss went non-finite and it was stopped (its metrics stop there).
    Nonfinite,
    /// It has not finished (collect only).
    Pending,
}

/// One row of `sweep.csv` (also `trials/NNNN/result.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialResult {
    /// Trial index.
    pub trial: usize,
    /// Its seed.
    pub seed: u64,
    /// Its parameters.
    pub params: BTreeMap<String, toml::Value>,
    /// How it ended.
    pub status: Status,
    /// Why it stopped, when it did.
    pub message: Option<String>,
    /// Epochs in its metrics.
    pub epochs: u64,
    /// Env steps of its last epoch.
    pub env_steps: u64,
    /// Final AverageEpRet: the mean of the last (up to) 100 epochs' AverageEpRet, as
    /// `psac compare` reports it.
    pub final_avg_ep_ret: Option<f64>,
    /// Success rate of the last epoch in which episodes ended.
    pub final_success_rate: Option<f64>,
    /// Env steps at the end of the first epoch with success rate ≥ 90%.
    pub steps_to_90: Option<u64>,
    /// Wall time of the run that trained it (s, its last metrics row); the members of a
    /// batch share theirs.
    pub wall_s: f64,
    /// The batched run that trained it (`None`: it ran alone, `psac sweep run`).
    pub batch: Option<usize>,
    /// Members of that run.
    pub batch_members: usize,
}

fn invalid(m: impl Into<String>) -> TrainError {
    TrainError::Invalid(m.into())
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> TrainError + '_ {
    move |e| TrainError::Io(format!("{}: {e}", path.display()))
}

impl SweepFile {
    /// Reads and checks a sweep file.
    pub fn load(path: &Path) -> Result<SweepFile, TrainError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| invalid(format!("cannot read sweep file {}: {e}", path.display())))?;
        let file: SweepFile = toml::from_str(&text)
            .map_err(|e| invalid(format!("{}: {}", path.display(), e.to_string().trim_end())))?;
        file.check()
            .map_err(|m| invalid(format!("{}: {m}", path.display())))?;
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
                Draw::Uniform([lo, hi]) if !(lo.is_finite() && hi.is_finite() && lo < hi) => {
                    return Err(format!(
                        "random.\"{key}\".uniform = [{lo}, {hi}]: needs finite lo < hi"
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
        Ok(())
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
fn value_text(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// The resolved config of trial `t` of `file` (found at `file_path`), run in `dir`.
fn trial_config(
    file: &SweepFile,
    file_path: &Path,
    t: &Trial,
    dir: &Path,
) -> Result<Config, TrainError> {
    let (text, origin) = match &file.base {
        Some(b) => {
            let p = file_path.parent().unwrap_or(Path::new(".")).join(b);
            let text = std::fs::read_to_string(&p).map_err(|e| {
                invalid(format!(
                    "{}: base = {}: cannot read {}: {e}",
                    file_path.display(),
                    b.display(),
                    p.display()
                ))
            })?;
            (text, p.display().to_string())
        }
        None => (String::new(), "built-in defaults".to_string()),
    };
    let mut set = file.set.clone();
    for (k, v) in &t.params {
        set.push(format!("{k}={v}"));
    }
    set.push(format!("run.seed={}", t.seed));
    set.push(format!(
        "run.out_dir={}",
        toml::Value::String(dir.display().to_string())
    ));
    let describe = || {
        let p: Vec<String> = t
            .params
            .iter()
            .map(|(k, v)| format!("{k}={}", value_text(v)))
            .chain([format!("seed {}", t.seed)])
            .collect();
        format!("trial {} ({})", t.index, p.join(", "))
    };
    let config = Config::from_toml_str(&text, &origin, &set)
        .and_then(|c| c.validate().map(|_| c))
        .map_err(|e| invalid(format!("{}: {e}", describe())))?;
    Ok(config)
}

/// What decides whether two trials can share one batched run: the config with the per-member
/// keys (and, for D-SAC, the seed) blanked out.
fn batch_key(c: &Config) -> String {
    let mut c = c.clone();
    let d = SacConfig::default();
    c.run.out_dir = PathBuf::new();
    c.sac.gamma = d.gamma;
    c.sac.tau = d.tau;
    c.sac.actor_lr = d.actor_lr;
    c.sac.critic_lr = d.critic_lr;
    c.sac.alpha_lr = d.alpha_lr;
    c.sac.initial_alpha = d.initial_alpha;
    c.sac.target_entropy = d.target_entropy;
    // P-SAC's pre-fill (the PSO plans, the random transitions) depends on the seed: its
    // members must share it.
    if c.train.algo == Algo::Dsac {
        c.run.seed = 0;
    }
    c.to_toml()
}

fn trial_dir(i: usize) -> String {
    format!("trials/{i:04}")
}

fn batch_dir(out: &Path, b: usize) -> PathBuf {
    out.join(format!("batches/{b:03}"))
}

/// `psac sweep plan`: the trials of `file_path`, their configs under `out/trials/`, and
/// `out/manifest.json`. Planning again into the same directory is a no-op; a directory that
/// holds another sweep is refused.
pub fn plan(file_path: &Path, out: &Path) -> Result<Manifest, TrainError> {
    let file = SweepFile::load(file_path)?;
    let points = file.points();
    let mut trials = Vec::new();
    let mut configs = Vec::new();
    for p in &points {
        for &seed in &file.seeds {
            let index = trials.len();
            let t = Trial {
                index,
                seed,
                params: p.clone(),
                dir: trial_dir(index),
                batch: 0,
            };
            configs.push(trial_config(&file, file_path, &t, &out.join(&t.dir))?);
            trials.push(t);
        }
    }
    // Batches: compatible trials in order of appearance, at most max_batch each.
    let mut groups: Vec<(String, Vec<usize>)> = Vec::new();
    for (i, c) in configs.iter().enumerate() {
        let key = batch_key(c);
        match groups.iter_mut().find(|(k, _)| *k == key) {
            Some((_, g)) => g.push(i),
            None => groups.push((key, vec![i])),
        }
    }
    let batches: Vec<Vec<usize>> = groups
        .into_iter()
        .flat_map(|(_, g)| {
            g.chunks(file.max_batch)
                .map(<[usize]>::to_vec)
                .collect::<Vec<_>>()
        })
        .collect();
    for (b, members) in batches.iter().enumerate() {
        for &i in members {
            trials[i].batch = b;
        }
    }
    let manifest = Manifest {
        sweep_file: file_path.display().to_string(),
        keys: file.keys(),
        trials,
        batches,
    };
    let path = out.join("manifest.json");
    if path.is_file() {
        let old = load_manifest(out)?;
        if old.trials != manifest.trials || old.batches != manifest.batches {
            return Err(invalid(format!(
                "{} holds another sweep (its manifest.json lists other trials); choose another \
                 --out or remove it",
                out.display()
            )));
        }
    }
    std::fs::create_dir_all(out).map_err(io(out))?;
    for (t, c) in manifest.trials.iter().zip(&configs) {
        let d = out.join(&t.dir);
        std::fs::create_dir_all(&d).map_err(io(&d))?;
        let p = d.join("config.toml");
        if !p.is_file() {
            write_atomic(&p, c.to_toml().as_bytes()).map_err(io(&p))?;
        }
    }
    let json = serde_json::to_string_pretty(&manifest).expect("plain data") + "\n";
    write_atomic(&path, json.as_bytes()).map_err(io(&path))?;
    Ok(manifest)
}

/// Reads `out/manifest.json`.
pub fn load_manifest(out: &Path) -> Result<Manifest, TrainError> {
    let path = out.join("manifest.json");
    let text = std::fs::read_to_string(&path).map_err(|e| {
        invalid(format!(
            "{}: {e} (is {} a sweep directory? `psac sweep plan` writes it)",
            path.display(),
            out.display()
        ))
    })?;
    serde_json::from_str(&text).map_err(|e| invalid(format!("{}: {e}", path.display())))
}

/// A trial's config as planned, to run in `out/<its dir>` wherever `out` is now.
fn planned_config(out: &Path, t: &Trial) -> Result<Config, TrainError> {
    let dir = out.join(&t.dir);
    Config::load(
        Some(&dir.join("config.toml")),
        &[format!(
            "run.out_dir={}",
            toml::Value::String(dir.display().to_string())
        )],
    )
    .map_err(|e| invalid(format!("trial {}: {e}", t.index)))
}

/// The result of a run directory from its own metrics.
pub fn result_of(
    rows: &[EpochRow],
    t: &Trial,
    status: Status,
    message: Option<String>,
    batch: Option<usize>,
    batch_members: usize,
) -> TrialResult {
    TrialResult {
        trial: t.index,
        seed: t.seed,
        params: t.params.clone(),
        status,
        message,
        epochs: rows.last().map_or(0, |r| r.epoch),
        env_steps: rows.last().map_or(0, |r| r.env_steps),
        final_avg_ep_ret: final_avg_ep_ret(rows),
        final_success_rate: rows.iter().rev().find_map(|r| r.success_rate),
        steps_to_90: steps_to(rows, 0.9),
        wall_s: rows.last().map_or(0.0, |r| r.wall_s),
        batch,
        batch_members,
    }
}

fn result_path(out: &Path, t: &Trial) -> PathBuf {
    out.join(&t.dir).join("result.json")
}

fn write_result(out: &Path, t: &Trial, r: &TrialResult) -> Result<(), TrainError> {
    let p = result_path(out, t);
    let json = serde_json::to_string_pretty(r).expect("plain data") + "\n";
    write_atomic(&p, json.as_bytes()).map_err(io(&p))
}

fn read_result(out: &Path, t: &Trial) -> Result<Option<TrialResult>, TrainError> {
    let p = result_path(out, t);
    if !p.is_file() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&p).map_err(io(&p))?;
    serde_json::from_str(&text).map(Some).map_err(|e| {
        TrainError::Invalid(format!(
            "{}: not a trial result ({e}); delete it to run trial {} again",
            p.display(),
            t.index
        ))
    })
}

/// Where runs execute: the learner's backend and the swarm's (P-SAC's plans).
pub struct Devices<'a> {
    /// The learner and env.
    pub train: Backend<'a>,
    /// PSO for P-SAC's pre-fill.
    pub pso: &'a planner::Backend,
}

/// Progress lines.
pub type Log<'a> = &'a dyn Fn(&str);

/// `psac sweep run --trial I`: trial `index` alone (a plain one-learner run in its directory;
/// resumed when it has a checkpoint, skipped when it has a result).
pub fn run_trial(
    out: &Path,
    index: usize,
    devices: &Devices,
    log: Log,
) -> Result<TrialResult, TrainError> {
    let manifest = load_manifest(out)?;
    let n = manifest.trials.len();
    let t = manifest.trials.get(index).ok_or_else(|| {
        invalid(format!(
            "--trial {index}: the sweep in {} has {n} trials (0..={})",
            out.display(),
            n.saturating_sub(1)
        ))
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
    let mut trainer = open_run(
        &config,
        vec![member(&config)],
        &devices.train,
        devices.pso,
        resume,
    )?;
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
    write_result(out, t, &r)?;
    Ok(r)
}

/// Trains batch `b` of the manifest (resuming it if it has a checkpoint) and writes its
/// trials' metrics, checkpoints and results.
fn run_batch(
    out: &Path,
    manifest: &Manifest,
    b: usize,
    devices: &Devices,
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
    // A resumed batch keeps its members; a fresh one trains only the trials not yet finished
    // (some may have been run alone with `psac sweep run --trial`).
    let members_file = dir.join(BATCH_TRIALS);
    let trials: Vec<&Trial> = if resume && members_file.is_file() {
        let text = std::fs::read_to_string(&members_file).map_err(io(&members_file))?;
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
        for t in &all {
            if read_result(out, t)?.is_none() {
                open.push(*t);
            }
        }
        open
    };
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
    config
        .check_members(configs.len())
        .map_err(|e| TrainError::Invalid(e.to_string()))?;
    if !resume && dir.exists() {
        // A batch interrupted before its first checkpoint starts over.
        std::fs::remove_dir_all(&dir).map_err(io(&dir))?;
    }
    let mut trainer = open_run(&config, members, &devices.train, devices.pso, resume)?;
    let ids: Vec<usize> = trials.iter().map(|t| t.index).collect();
    write_atomic(&members_file, &serde_json::to_vec(&ids).expect("numbers"))
        .map_err(io(&members_file))?;
    let k = trials.len();
    // Each member's varied keys, for the legends of `psac plot` on the batch directory.
    let labels: Vec<String> = trials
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
        .collect();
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
    let all_stopped = match outcome {
        Ok(_) => None,
        Err(e @ TrainError::NonFinite { .. }) => Some(e.to_string()),
        Err(e) => return Err(e),
    };
    let rows = read_rows(&dir).map_err(TrainError::Io)?;
    for (m, t) in trials.iter().enumerate() {
        let tdir = out.join(&t.dir);
        if read_result(out, t)?.is_some() {
            // Finished alone while this batch was stopped: its own files are kept as they are.
            log(&format!(
                "trial {}: already finished on its own; its files are kept",
                t.index
            ));
            continue;
        }
        let mut own: Vec<EpochRow> = rows.iter().filter(|r| r.member == m).cloned().collect();
        for r in &mut own {
            r.member = 0;
        }
        let (mut metrics, _) = MetricsLog::open(&tdir, 0, 1).map_err(io(&tdir))?;
        for r in &own {
            metrics.append(r).map_err(io(&tdir))?;
        }
        let stopped = trainer.stopped[m].clone();
        let (status, message) = match (&stopped, &all_stopped) {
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
        let r = result_of(&own, t, status, message, Some(b), k);
        write_result(out, t, &r)?;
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
    devices: &Devices,
    log: Log,
) -> Result<Vec<TrialResult>, TrainError> {
    let _lock = crate::train::lock::acquire(out)?;
    let manifest = plan(file_path, out)?;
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
        run_batch(out, &manifest, b, devices, log)?;
        if STOP.load(Ordering::SeqCst) && b + 1 < manifest.batches.len() {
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

/// The CSV header for these keys.
pub fn csv_header(keys: &[String]) -> Vec<String> {
    let mut h = vec!["trial".to_string(), "seed".to_string()];
    h.extend(keys.iter().cloned());
    h.extend(
        [
            "status",
            "epochs",
            "env_steps",
            "final_avg_ep_ret",
            "final_success_rate",
            "steps_to_90",
            "wall_s",
            "batch",
            "batch_members",
        ]
        .map(String::from),
    );
    h
}

/// The CSV cells of `r` for these keys (empty for missing values).
pub fn csv_row(keys: &[String], r: &TrialResult) -> Vec<String> {
    let opt = |x: Option<f64>| x.map_or(String::new(), |v| v.to_string());
    let mut c = vec![r.trial.to_string(), r.seed.to_string()];
    c.extend(
        keys.iter()
            .map(|k| r.params.get(k).map_or(String::new(), value_text)),
    );
    c.extend([
        format!("{:?}", r.status).to_lowercase(),
        r.epochs.to_string(),
        r.env_steps.to_string(),
        opt(r.final_avg_ep_ret),
        opt(r.final_success_rate),
        r.steps_to_90.map_or(String::new(), |v| v.to_string()),
        r.wall_s.to_string(),
        r.batch.map_or(String::new(), |v| v.to_string()),
        r.batch_members.to_string(),
    ]);
    c
}

/// `sweep.csv`: the header and a row per trial, quoted by the `csv` crate.
pub fn sweep_csv(keys: &[String], results: &[TrialResult]) -> Vec<u8> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(csv_header(keys)).expect("in memory");
    for r in results {
        w.write_record(csv_row(keys, r)).expect("in memory");
    }
    w.into_inner().expect("in memory")
}

/// `psac sweep collect`: `out/sweep.csv` and `out/sweep.png` from every trial's result
/// (unfinished trials are rows with status `pending`).
pub fn collect(out: &Path) -> Result<Vec<TrialResult>, TrainError> {
    let manifest = load_manifest(out)?;
    let mut results = Vec::new();
    for t in &manifest.trials {
        // The figures come from the trial's own metrics (result.json keeps how it ended).
        let finished = read_result(out, t)?
            .map(|r| -> Result<TrialResult, TrainError> {
                let rows = read_rows(&out.join(&t.dir)).map_err(TrainError::Io)?;
                Ok(result_of(
                    &rows,
                    t,
                    r.status,
                    r.message,
                    r.batch,
                    r.batch_members,
                ))
            })
            .transpose()?;
        results.push(finished.unwrap_or_else(|| TrialResult {
            trial: t.index,
            seed: t.seed,
            params: t.params.clone(),
            status: Status::Pending,
            message: None,
            epochs: 0,
            env_steps: 0,
            final_avg_ep_ret: None,
            final_success_rate: None,
            steps_to_90: None,
            wall_s: 0.0,
            batch: None,
            batch_members: 0,
        }));
    }
    let p = out.join("sweep.csv");
    write_atomic(&p, &sweep_csv(&manifest.keys, &results)).map_err(io(&p))?;
    sweep_png(out, &manifest, &results).map_err(TrainError::Io)?;
    Ok(results)
}

/// The numeric abscissa of a parameter value (non-numeric values: their rank among the
/// distinct values).
fn abscissa(key_values: &[toml::Value], v: &toml::Value) -> f64 {
    match v {
        toml::Value::Float(x) => *x,
        toml::Value::Integer(i) => *i as f64,
        other => {
            let mut distinct: Vec<String> = key_values.iter().map(value_text).collect();
            distinct.sort();
            distinct.dedup();
            distinct
                .iter()
                .position(|d| *d == value_text(other))
                .unwrap_or(0) as f64
        }
    }
}

fn sweep_png(out: &Path, m: &Manifest, results: &[TrialResult]) -> Result<(), String> {
    use crate::plot::{panels_png, Panel, Series};
    let keys: Vec<String> = if m.keys.is_empty() {
        vec!["seed".into()]
    } else {
        m.keys.clone()
    };
    let value = |r: &TrialResult, k: &str| -> Option<toml::Value> {
        if k == "seed" && m.keys.is_empty() {
            Some(toml::Value::Integer(r.seed as i64))
        } else {
            r.params.get(k).cloned()
        }
    };
    let mut panels = Vec::new();
    for (metric, f) in [
        (
            "final AverageEpRet",
            (|r: &TrialResult| r.final_avg_ep_ret) as fn(&TrialResult) -> Option<f64>,
        ),
        ("final success rate", |r: &TrialResult| r.final_success_rate),
    ] {
        for k in &keys {
            let all: Vec<toml::Value> = results.iter().filter_map(|r| value(r, k)).collect();
            let xs: Vec<f64> = all.iter().map(|v| abscissa(&all, v)).collect();
            let log = xs.iter().all(|&x| x > 0.0)
                && xs.iter().cloned().fold(0.0, f64::max)
                    >= 10.0 * xs.iter().cloned().fold(f64::INFINITY, f64::min);
            let tx = |x: f64| if log { x.log10() } else { x };
            let dots: Vec<(f64, f64)> = results
                .iter()
                .filter_map(|r| Some((tx(abscissa(&all, &value(r, k)?)), f(r)?)))
                .collect();
            // The mean over the trials at each value (seeds and the other keys).
            let mut by_x: BTreeMap<i64, (f64, f64, usize)> = BTreeMap::new();
            for &(x, y) in &dots {
                let e = by_x.entry((x * 1e9).round() as i64).or_insert((x, 0.0, 0));
                e.1 += y;
                e.2 += 1;
            }
            let points = by_x.values().map(|&(x, s, n)| (x, s / n as f64)).collect();
            panels.push(Panel {
                title: format!("{metric} vs {k}"),
                x_desc: if log { format!("log10 {k}") } else { k.clone() },
                y_desc: metric.into(),
                series: vec![Series {
                    label: "trials (dots), mean (line)".into(),
                    points,
                    band: Vec::new(),
                    dots,
                }],
                y_clip: metric.contains("rate").then_some((0.0, 1.0)),
            });
        }
    }
    panels_png(
        &out.join("sweep.png"),
        &format!("sweep {}: {} trials", out.display(), results.len()),
        &panels,
        keys.len(),
    )
}

/// `psac sweep score RUN_DIR`: a run directory's result from its own metrics (for Optuna's
/// ask/tell loop and other external searchers).
pub fn score(dir: &Path) -> Result<TrialResult, TrainError> {
    let rows = read_rows(dir).map_err(invalid)?;
    if rows.is_empty() {
        return Err(invalid(format!(
            "{}: no epochs in metrics.jsonl yet",
            dir.display()
        )));
    }
    let config = Config::load(Some(&dir.join("config.toml")), &[]).ok();
    let t = Trial {
        index: 0,
        seed: config.map_or(0, |c| c.run.seed),
        params: BTreeMap::new(),
        dir: dir.display().to_string(),
        batch: 0,
    };
    Ok(result_of(&rows, &t, Status::Done, None, None, 1))
}
