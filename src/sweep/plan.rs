//! The plan of a sweep: its trials (every point × seed), which of them share a batched run
//! ([`MEMBER_KEYS`]), their resolved configs and directories, and `DIR/manifest.json`
//! ([`plan`], [`load_manifest`]).

use super::file::{value_text, SweepFile};
use super::{invalid, io};
use crate::config::{Algo, Config, SacConfig};
use crate::train::metrics::write_atomic;
use crate::train::TrainError;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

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
    /// The command line's `--set` overrides, applied to every trial after the file's `set`.
    #[serde(default)]
    pub set: Vec<String>,
}

/// The resolved config of trial `t` of `file` (found at `file_path`), run in `dir`.
fn trial_config(
    file: &SweepFile,
    from_file: usize,
    file_path: &Path,
    t: &Trial,
    dir: &Path,
) -> Result<Config, TrainError> {
    let (text, origin) = match &file.base {
        Some(b) => {
            let p = file_path.parent().unwrap_or(Path::new(".")).join(b);
            let text = std::fs::read_to_string(&p).map_err(|e| {
                invalid(
                    file_path.display().to_string(),
                    format!("base = {}: cannot read {}: {e}", b.display(), p.display()),
                )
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
    let load = |set: &[String]| {
        Config::from_toml_str(&text, &origin, set).and_then(|c| c.validate().map(|_| c))
    };
    let config = load(&set).map_err(|e| {
        // Blame what the user wrote: the file's `set`, the command line's `--set`, or the
        // varied key, each tried alone on the base; the trial when only the mix fails.
        if let Err(e) = load(&[]) {
            return invalid(
                format!("{}: base ({origin})", file_path.display()),
                e.to_string(),
            );
        }
        // The entry's own message, not the base file's name (the base alone loads).
        let alone = |e: crate::config::ConfigError| match e {
            crate::config::ConfigError::Parse { message, .. } => message,
            other => other.to_string(),
        };
        for (k, entry) in file.set.iter().enumerate() {
            if let Err(e) = load(std::slice::from_ref(entry)).map_err(alone) {
                let whose = if k < from_file {
                    format!("{}: set = \"{entry}\"", file_path.display())
                } else {
                    format!("--set {entry}")
                };
                return invalid(whose, e);
            }
        }
        for (key, v) in &t.params {
            if let Err(e) = load(&[format!("{key}={v}")]).map_err(alone) {
                let table = if file.grid.contains_key(key) {
                    "grid"
                } else if file.random.contains_key(key) {
                    "random"
                } else {
                    "list"
                };
                return invalid(
                    format!(
                        "{}: [{table}] key `{key}` = {}",
                        file_path.display(),
                        value_text(v)
                    ),
                    e,
                );
            }
        }
        invalid(describe(), e.to_string())
    })?;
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

pub(super) fn batch_dir(out: &Path, b: usize) -> PathBuf {
    out.join(format!("batches/{b:03}"))
}

/// `psac sweep plan`: the trials of `file_path` (with `set`, the command line's overrides,
/// after the file's own), their configs under `out/trials/`, and `out/manifest.json`.
/// Planning again into the same directory is a no-op; a directory that holds another sweep
/// (other trials, or other overrides) is refused.
pub fn plan(file_path: &Path, out: &Path, set: &[String]) -> Result<Manifest, TrainError> {
    let mut file = SweepFile::load(file_path)?;
    let from_file = file.set.len();
    file.set.extend(set.iter().cloned());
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
            configs.push(trial_config(
                &file,
                from_file,
                file_path,
                &t,
                &out.join(&t.dir),
            )?);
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
        set: set.to_vec(),
    };
    let path = out.join("manifest.json");
    if path.is_file() {
        let old = load_manifest(out)?;
        if old.trials != manifest.trials || old.batches != manifest.batches {
            return Err(invalid(
                out.display().to_string(),
                "holds another sweep (its manifest.json lists other trials); choose another \
                 --out or remove it",
            ));
        }
        if old.set != manifest.set {
            return Err(invalid(
                out.display().to_string(),
                format!(
                    "was planned with --set {:?}, not {:?}: continue it with the same overrides, \
                     or choose another --out",
                    old.set, manifest.set
                ),
            ));
        }
    }
    std::fs::create_dir_all(out).map_err(io(out))?;
    let planned =
        crate::files::provenance::Provenance::here("none yet (planned by psac sweep plan)")
            .toml_comment();
    for (t, c) in manifest.trials.iter().zip(&configs) {
        let d = out.join(&t.dir);
        std::fs::create_dir_all(&d).map_err(io(&d))?;
        let p = d.join("config.toml");
        if !p.is_file() {
            write_atomic(&p, (planned.clone() + &c.to_toml()).as_bytes()).map_err(io(&p))?;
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
        invalid(
            path.display().to_string(),
            format!(
                "{e} (is {} a sweep directory? `psac sweep plan` writes it)",
                out.display()
            ),
        )
    })?;
    serde_json::from_str(&text).map_err(|e| invalid(path.display().to_string(), e.to_string()))
}

/// A trial's config as planned, to run in `out/<its dir>` wherever `out` is now.
pub(super) fn planned_config(out: &Path, t: &Trial) -> Result<Config, TrainError> {
    let dir = out.join(&t.dir);
    Config::load(
        Some(&dir.join("config.toml")),
        &[format!(
            "run.out_dir={}",
            toml::Value::String(dir.display().to_string())
        )],
    )
    .map_err(|e| invalid(format!("trial {}", t.index), e.to_string()))
    .inspect(|c| {
        crate::train::threads::use_threads(c);
    })
}
