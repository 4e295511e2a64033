//! Per-epoch metrics: `DIR/metrics.csv` and `DIR/metrics.jsonl`, one row per epoch and member.
//! Learner statistics are summed on the device and read back once per epoch.

use super::checkpoint::Counters;
use super::tensor_env::EpisodeStats;
use crate::sac::STAT_NAMES;
use burn::tensor::{Device, Tensor};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

/// One epoch of one member.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochRow {
    /// Epoch number (1-based).
    pub epoch: u64,
    /// Member of a batched learner (0 for one learner).
    pub member: usize,
    /// Env steps so far (all instances of all members).
    pub env_steps: u64,
    /// Gradient steps so far.
    pub updates: u64,
    /// Episodes that ended in this epoch (this member's instances).
    pub episodes: u64,
    /// Of those, the fraction that reached the goal (none ended: null).
    pub success_rate: Option<f64>,
    /// Fraction that hit a wire.
    pub collision_rate: Option<f64>,
    /// Fraction that left the joint range.
    pub out_of_range_rate: Option<f64>,
    /// Fraction that timed out.
    pub timeout_rate: Option<f64>,
    /// AverageEpRet: their mean return.
    pub avg_ep_ret: Option<f64>,
    /// Mean critic loss (mean of the two critics' MSE) over the epoch's updates.
    pub q_loss: Option<f64>,
    /// Mean actor loss.
    pub pi_loss: Option<f64>,
    /// Mean temperature α.
    pub alpha: Option<f64>,
    /// Mean policy entropy estimate −E[log π].
    pub entropy: Option<f64>,
    /// Gradient steps per second of wall time in this epoch.
    pub updates_per_s: f64,
    /// Env steps per second of wall time in this epoch.
    pub env_steps_per_s: f64,
    /// Wall time of the run so far (s).
    pub wall_s: f64,
}

impl EpochRow {
    /// A row from the epoch's counts.
    pub fn new(
        member: usize,
        c: &Counters,
        e: &EpisodeStats,
        stats: Option<[f64; 4]>,
        updates: u64,
        steps: u64,
        wall: f64,
    ) -> EpochRow {
        let frac = |x: u64| (e.episodes > 0).then(|| x as f64 / e.episodes as f64);
        EpochRow {
            epoch: c.epoch,
            member,
            env_steps: c.env_steps,
            updates: c.updates,
            episodes: e.episodes,
            success_rate: frac(e.success),
            collision_rate: frac(e.collision),
            out_of_range_rate: frac(e.out_of_range),
            timeout_rate: frac(e.timeout),
            avg_ep_ret: (e.episodes > 0).then(|| e.return_sum / e.episodes as f64),
            q_loss: stats.map(|s| s[0]),
            pi_loss: stats.map(|s| s[1]),
            alpha: stats.map(|s| s[2]),
            entropy: stats.map(|s| s[3]),
            updates_per_s: updates as f64 / wall.max(1e-9),
            env_steps_per_s: steps as f64 / wall.max(1e-9),
            wall_s: c.wall_s,
        }
    }
}

/// The CSV columns, in order.
pub const CSV_HEADER: &str = "epoch,member,env_steps,updates,episodes,success_rate,collision_rate,\
out_of_range_rate,timeout_rate,avg_ep_ret,q_loss,pi_loss,alpha,entropy,updates_per_s,env_steps_per_s,wall_s";

fn csv_line(r: &EpochRow) -> String {
    let o = |x: Option<f64>| x.map(|v| v.to_string()).unwrap_or_default();
    format!(
        "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
        r.epoch,
        r.member,
        r.env_steps,
        r.updates,
        r.episodes,
        o(r.success_rate),
        o(r.collision_rate),
        o(r.out_of_range_rate),
        o(r.timeout_rate),
        o(r.avg_ep_ret),
        o(r.q_loss),
        o(r.pi_loss),
        o(r.alpha),
        o(r.entropy),
        r.updates_per_s,
        r.env_steps_per_s,
        r.wall_s
    )
}

/// Reads `DIR/metrics.jsonl`.
pub fn read_rows(dir: &Path) -> Result<Vec<EpochRow>, String> {
    let path = dir.join("metrics.jsonl");
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .enumerate()
        .map(|(i, l)| {
            serde_json::from_str(l).map_err(|e| format!("{} line {}: {e}", path.display(), i + 1))
        })
        .collect()
}

/// The two metrics files of a run, appended per epoch.
pub struct MetricsLog {
    csv: PathBuf,
    jsonl: PathBuf,
}

impl MetricsLog {
    /// Opens the files for a run that has finished `epochs` epochs: rows of later epochs (written
    /// after the last checkpoint by a run that was then killed) are dropped, so a resumed run
    /// continues with no gap and no duplicate.
    pub fn open(dir: &Path, epochs: u64) -> std::io::Result<MetricsLog> {
        let log = MetricsLog {
            csv: dir.join("metrics.csv"),
            jsonl: dir.join("metrics.jsonl"),
        };
        let kept: Vec<EpochRow> = if epochs == 0 {
            Vec::new()
        } else {
            read_rows(dir)
                .map_err(std::io::Error::other)?
                .into_iter()
                .filter(|r| r.epoch <= epochs)
                .collect()
        };
        let mut csv = format!("{CSV_HEADER}\n");
        let mut jsonl = String::new();
        for r in &kept {
            csv += &(csv_line(r) + "\n");
            jsonl += &(serde_json::to_string(r).expect("plain data") + "\n");
        }
        write_atomic(&log.csv, csv.as_bytes())?;
        write_atomic(&log.jsonl, jsonl.as_bytes())?;
        Ok(log)
    }

    /// Appends one row to both files.
    pub fn append(&mut self, r: &EpochRow) -> std::io::Result<()> {
        for (path, line) in [
            (&self.csv, csv_line(r)),
            (&self.jsonl, serde_json::to_string(r).expect("plain data")),
        ] {
            let mut f = std::fs::OpenOptions::new().append(true).open(path)?;
            writeln!(f, "{line}")?;
            f.sync_data()?;
        }
        Ok(())
    }
}

/// Writes a file through a temporary and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(tmp, path)
}

/// A member's first non-finite statistic: (name, gradient step).
pub type NonFinite = (&'static str, u64);

/// A metrics column: its name and how to read it off a row.
type Column<'a> = (&'a str, fn(&EpochRow) -> Option<f64>);

/// Sums of the learner statistics over an epoch, kept on the device, and the first gradient
/// step at which each became non-finite.
pub struct StatsAccum {
    sum: Tensor<2>,
    first_bad: Tensor<2>,
    count: u64,
}

impl StatsAccum {
    /// Nothing yet, for `k` members.
    pub fn new(k: usize, device: &Device) -> StatsAccum {
        StatsAccum {
            sum: Tensor::zeros([k, 4], device),
            first_bad: Tensor::full([k, 4], f32::INFINITY, device),
            count: 0,
        }
    }

    /// Adds one update's `[K, 4]` statistics, taken at gradient step `update`.
    pub fn add(&mut self, stats: Tensor<2>, update: u64) {
        let bad = stats.clone().is_finite().bool_not();
        let at = self.first_bad.clone().full_like(update as f32);
        let flagged = self.first_bad.clone().mask_where(bad, at);
        self.first_bad = self.first_bad.clone().min_pair(flagged);
        self.sum = self.sum.clone() + stats;
        self.count += 1;
    }

    /// The per-member means (None without updates) and, per member, its first non-finite
    /// statistic if any: (name, gradient step). One read-back.
    pub fn finish(self) -> (Option<Vec<[f64; 4]>>, Vec<Option<NonFinite>>) {
        let k = self.sum.dims()[0];
        if self.count == 0 {
            return (None, vec![None; k]);
        }
        let both = Tensor::cat(vec![self.sum, self.first_bad], 1);
        let v: Vec<f32> = both.into_data().try_into_vec().expect("float32");
        let mut means = Vec::with_capacity(k);
        let mut bad = Vec::with_capacity(k);
        for m in 0..k {
            let row = &v[m * 8..m * 8 + 8];
            means.push(std::array::from_fn(|j| row[j] as f64 / self.count as f64));
            let mut first: Option<NonFinite> = None;
            for j in 0..4 {
                let at = row[4 + j];
                if at.is_finite() && first.is_none_or(|(_, b)| (at as u64) < b) {
                    first = Some((STAT_NAMES[j], at as u64));
                }
            }
            bad.push(first);
        }
        (Some(means), bad)
    }
}

/// `psac plot DIR`: the learning curves of `DIR/metrics.jsonl` as `DIR/learning_curves.png`.
pub fn plot_run(dir: &Path) -> Result<PathBuf, String> {
    use crate::plot::{panels_png, Panel, Series};
    let rows = read_rows(dir)?;
    if rows.is_empty() {
        return Err(format!("{}: no epochs in metrics.jsonl yet", dir.display()));
    }
    let members = rows.iter().map(|r| r.member).max().unwrap_or(0) + 1;
    let series = |label: &str, m: usize, f: fn(&EpochRow) -> Option<f64>| Series {
        label: if members > 1 {
            format!("{label} (member {m})")
        } else {
            label.to_string()
        },
        points: rows
            .iter()
            .filter(|r| r.member == m)
            .filter_map(|r| f(r).map(|y| (r.env_steps as f64, y)))
            .collect(),
        band: Vec::new(),
        dots: Vec::new(),
    };
    let panel = |title: &str, y: &str, curves: &[Column]| Panel {
        title: title.into(),
        x_desc: "env steps".into(),
        y_desc: y.into(),
        series: (0..members)
            .flat_map(|m| curves.iter().map(move |(l, f)| (m, *l, *f)))
            .map(|(m, l, f)| series(l, m, f))
            .collect(),
    };
    let panels = [
        panel(
            "AverageEpRet",
            "mean episode return",
            &[("AverageEpRet", |r| r.avg_ep_ret)],
        ),
        panel(
            "How episodes end",
            "fraction of episodes",
            &[
                ("success", |r| r.success_rate),
                ("collision", |r| r.collision_rate),
                ("out of range", |r| r.out_of_range_rate),
                ("time-out", |r| r.timeout_rate),
            ],
        ),
        panel(
            "Losses",
            "loss",
            &[("Q loss", |r| r.q_loss), ("π loss", |r| r.pi_loss)],
        ),
        panel(
            "Temperature and entropy",
            "value",
            &[("α", |r| r.alpha), ("entropy", |r| r.entropy)],
        ),
    ];
    let out = dir.join("learning_curves.png");
    panels_png(
        &out,
        &format!("{}: learning curves", dir.display()),
        &panels,
        2,
    )?;
    Ok(out)
}
