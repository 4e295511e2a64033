//! The results of a sweep: how a trial ended ([`Status`]), its row ([`TrialResult`], from its
//! own metrics), `trials/NNNN/result.json`, `DIR/sweep.csv` and `DIR/sweep.png` ([`collect`]),
//! and the score of any run directory ([`score`]).

use super::file::value_text;
use super::plan::{load_manifest, Manifest, Trial};
use super::{invalid, io};
use crate::config::Config;
use crate::error::InputError;
use crate::train::metrics::{
    final_avg_ep_ret, read_rows, steps_to, windowed_avg_ep_ret, write_atomic, EpochRow,
};
use crate::train::TrainError;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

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
    /// Final AverageEpRet: the last epoch's (the last with episodes).
    pub final_avg_ep_ret: Option<f64>,
    /// The mean AverageEpRet over the last (up to) 100 epochs with episodes.
    #[serde(default)]
    pub avg_ep_ret_last_100: Option<f64>,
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
        avg_ep_ret_last_100: windowed_avg_ep_ret(rows),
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

/// Writes `trials/NNNN/result.json`: `r` and the provenance of the session that trained it on
/// `adapter` (`"provenance"`).
pub(super) fn write_result(
    out: &Path,
    t: &Trial,
    r: &TrialResult,
    adapter: &str,
) -> Result<(), TrainError> {
    let p = result_path(out, t);
    let mut v = serde_json::to_value(r).expect("plain data");
    v["provenance"] = crate::files::provenance::Provenance::here(adapter).json();
    let json = serde_json::to_string_pretty(&v).expect("plain data") + "\n";
    write_atomic(&p, json.as_bytes()).map_err(io(&p))
}

pub(super) fn read_result(out: &Path, t: &Trial) -> Result<Option<TrialResult>, TrainError> {
    let p = result_path(out, t);
    if !p.is_file() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&p).map_err(io(&p))?;
    serde_json::from_str(&text).map(Some).map_err(|e| {
        TrainError::Input(InputError::about(
            p.display().to_string(),
            format!(
                "not a trial result ({e}); delete it to run trial {} again",
                t.index
            ),
        ))
    })
}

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
            "avg_ep_ret_last_100",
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
        opt(r.avg_ep_ret_last_100),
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
            avg_ep_ret_last_100: None,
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
    write_hparams(out, &manifest, &results)?;
    Ok(results)
}

/// The event file of a sweep's HParams experiment (`tensorboard --logdir DIR`, HParams tab).
pub const HPARAMS_FILE: &str = "events.out.tfevents.hparams";

/// The scalars each finished trial reports to the HParams tab (its `sweep.csv` figures).
pub const HPARAMS_METRICS: [&str; 4] = [
    "hparams/final_avg_ep_ret",
    "hparams/avg_ep_ret_last_100",
    "hparams/final_success_rate",
    "hparams/steps_to_90",
];

/// TensorBoard's HParams tab for the sweep: the experiment (the varied keys and the seed,
/// the metrics) in `DIR/events.out.tfevents.hparams`, and each trial that has run as a session
/// in `DIR/trials/NNNN/tb/events.out.tfevents.hparams` (its keys' values, its final figures,
/// success or failure), rewritten at every collect.
fn write_hparams(out: &Path, m: &Manifest, results: &[TrialResult]) -> Result<(), TrainError> {
    use crate::train::tensorboard::{hparams_experiment, hparams_session, HValue};
    let value = |v: &toml::Value| match v {
        toml::Value::Integer(i) => HValue::Number(*i as f64),
        toml::Value::Float(x) => HValue::Number(*x),
        toml::Value::Boolean(b) => HValue::Bool(*b),
        toml::Value::String(s) => HValue::Text(s.clone()),
        other => HValue::Text(other.to_string()),
    };
    let hparams = |r: &TrialResult| -> Vec<(String, HValue)> {
        let mut h: Vec<(String, HValue)> = m
            .keys
            .iter()
            .filter_map(|k| Some((k.clone(), value(r.params.get(k)?))))
            .collect();
        h.push(("seed".into(), HValue::Number(r.seed as f64)));
        h
    };
    let now = crate::train::metrics::unix_now();
    let example = results.first().map(hparams).unwrap_or_default();
    let p = out.join(HPARAMS_FILE);
    write_atomic(&p, &hparams_experiment(now, &example, &HPARAMS_METRICS)).map_err(io(&p))?;
    for (r, t) in results.iter().zip(&m.trials) {
        if r.status == Status::Pending {
            continue;
        }
        let figures = [
            r.final_avg_ep_ret,
            r.avg_ep_ret_last_100,
            r.final_success_rate,
            r.steps_to_90.map(|s| s as f64),
        ];
        let values: Vec<(String, f32)> = HPARAMS_METRICS
            .iter()
            .zip(figures)
            .filter_map(|(tag, v)| Some((tag.to_string(), v? as f32)))
            .collect();
        let tb = out.join(&t.dir).join("tb");
        std::fs::create_dir_all(&tb).map_err(io(&tb))?;
        let p = tb.join(HPARAMS_FILE);
        let bytes = hparams_session(
            now,
            &t.dir,
            &hparams(r),
            r.env_steps as i64,
            &values,
            r.status == Status::Done,
        );
        write_atomic(&p, &bytes).map_err(io(&p))?;
    }
    Ok(())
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
        crate::plot::Preset::Screen,
    )
}

/// `psac sweep score RUN_DIR`: a run directory's result from its own metrics (for Optuna's
/// ask/tell loop and other external searchers).
pub fn score(dir: &Path) -> Result<TrialResult, TrainError> {
    let rows = read_rows(dir).map_err(|m| invalid(dir.display().to_string(), m))?;
    if rows.is_empty() {
        return Err(invalid(
            dir.display().to_string(),
            "no epochs in metrics.jsonl yet",
        ));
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
