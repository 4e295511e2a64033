//! Per-epoch metrics: `DIR/metrics.csv` and `DIR/metrics.jsonl`, one row per epoch and member.
//! Learner statistics are summed on the device and read back once per epoch.

mod episodes;
mod plot;

pub use episodes::{append_episodes, open_episodes, read_episodes, EpisodeRow, EPISODES_FILE};
pub use plot::{plot_rows, plot_run, MEMBER_LABELS};

use super::checkpoint::Counters;
use crate::env::tensor::EpisodeStats;
use crate::sac::STAT_NAMES;
use burn::tensor::{Device, Tensor};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

/// One epoch of one member.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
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
    /// Success rate of the deterministic policy when evaluated after this epoch
    /// (`train.eval_every`; null when not evaluated).
    #[serde(default)]
    pub eval_success_rate: Option<f64>,
    /// Its mean return.
    #[serde(default)]
    pub eval_return: Option<f64>,
    /// When the row was written (seconds since the Unix epoch; TensorBoard's wall time).
    /// Null in rows written before psac recorded it.
    #[serde(default)]
    pub unix_time: Option<f64>,
}

/// Now, in seconds since the Unix epoch.
pub fn unix_now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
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
            eval_success_rate: None,
            eval_return: None,
            unix_time: Some(unix_now()),
        }
    }
}

/// The CSV header: the row's field names, in order.
pub fn csv_header() -> String {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.serialize(EpochRow::default()).expect("plain data");
    let text = String::from_utf8(w.into_inner().expect("in memory")).expect("ASCII");
    text.lines().next().expect("a header line").to_string()
}

/// One CSV line (no newline): empty cells for missing values, floats in their shortest
/// round-trip form.
pub fn csv_line(r: &EpochRow) -> String {
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    w.serialize(r).expect("plain data");
    let text = String::from_utf8(w.into_inner().expect("in memory")).expect("ASCII");
    text.trim_end().to_string()
}

/// Reads `DIR/metrics.csv` back (for tools and tests: the run itself reads the JSON lines).
pub fn read_csv(dir: &Path) -> Result<Vec<EpochRow>, String> {
    let path = dir.join("metrics.csv");
    let mut r = csv::Reader::from_path(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    r.deserialize()
        .map(|row| row.map_err(|e| format!("{}: {e}", path.display())))
        .collect()
}

/// The TensorBoard scalars of a row, tagged as Stable-Baselines3 tags its own.
pub fn tb_scalars(r: &EpochRow) -> Vec<(String, f32)> {
    let all = [
        ("rollout/ep_rew_mean", r.avg_ep_ret),
        ("rollout/success_rate", r.success_rate),
        ("rollout/collision_rate", r.collision_rate),
        ("rollout/out_of_range_rate", r.out_of_range_rate),
        ("rollout/timeout_rate", r.timeout_rate),
        ("rollout/episodes", Some(r.episodes as f64)),
        ("train/critic_loss", r.q_loss),
        ("train/actor_loss", r.pi_loss),
        ("train/ent_coef", r.alpha),
        ("train/entropy", r.entropy),
        ("train/n_updates", Some(r.updates as f64)),
        ("eval/success_rate", r.eval_success_rate),
        ("eval/mean_reward", r.eval_return),
        ("time/fps", Some(r.env_steps_per_s)),
        ("time/updates_per_s", Some(r.updates_per_s)),
    ];
    all.into_iter()
        .filter_map(|(t, v)| v.map(|v| (t.to_string(), v as f32)))
        .collect()
}

/// The TensorBoard event file of member `m` of `members`: `DIR/tb/` for one learner,
/// `DIR/tb/member-M/` for each of several (one run each in TensorBoard's list).
pub fn tb_file(dir: &Path, m: usize, members: usize) -> PathBuf {
    let tb = dir.join("tb");
    let d = if members > 1 {
        tb.join(format!("member-{m}"))
    } else {
        tb
    };
    d.join(super::tensorboard::FILE_NAME)
}

/// A row's TensorBoard record (step = env steps, wall time = when the row was written, in
/// Unix seconds; the run's wall seconds for a row from before psac recorded that).
fn tb_record(r: &EpochRow) -> Vec<u8> {
    super::tensorboard::record(
        &super::tensorboard::Event {
            wall_time: r.unix_time.unwrap_or(r.wall_s),
            step: r.env_steps as i64,
            file_version: None,
            scalars: tb_scalars(r),
        }
        .encode(),
    )
}

/// The most a metrics file may hold (bytes): a row is about 600, so 1.7 million epochs.
pub const METRICS_MAX: u64 = 1 << 30;

/// Reads `DIR/metrics.jsonl`.
pub fn read_rows(dir: &Path) -> Result<Vec<EpochRow>, String> {
    let path = dir.join("metrics.jsonl");
    let text = crate::files::read_text(&path, METRICS_MAX)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    parse_rows(&text, &path, false)
}

/// The rows of a metrics.jsonl text (`path` names it in errors). With `torn_tail`, a last
/// line without its newline that does not parse (cut short by a kill mid-write) is dropped.
fn parse_rows(text: &str, path: &Path, torn_tail: bool) -> Result<Vec<EpochRow>, String> {
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    let mut rows = Vec::with_capacity(lines.len());
    for (i, l) in lines.iter().enumerate() {
        match serde_json::from_str::<EpochRow>(l) {
            Ok(r) => rows.push(r),
            Err(_) if torn_tail && i + 1 == lines.len() && !text.ends_with('\n') => {}
            Err(e) => return Err(format!("{} line {}: {e}", path.display(), i + 1)),
        }
    }
    Ok(rows)
}

/// The metrics files of a run, appended per epoch: `metrics.csv`, `metrics.jsonl` and the
/// TensorBoard event files under `tb/`.
pub struct MetricsLog {
    csv: PathBuf,
    jsonl: PathBuf,
    dir: PathBuf,
    members: usize,
}

impl MetricsLog {
    /// Opens the files of a run of `members` learners that has finished `epochs` epochs: rows
    /// of later epochs (written after the last checkpoint by a run that was then killed) are
    /// dropped, so a resumed run continues with no gap and no duplicate; the event files are
    /// written anew from the rows kept.
    /// Returns the log and the rows kept.
    pub fn open(
        dir: &Path,
        epochs: u64,
        members: usize,
    ) -> std::io::Result<(MetricsLog, Vec<EpochRow>)> {
        let log = MetricsLog {
            csv: dir.join("metrics.csv"),
            jsonl: dir.join("metrics.jsonl"),
            dir: dir.to_path_buf(),
            members: members.max(1),
        };
        let kept = log.kept(epochs)?;
        let mut csv = csv_header() + "\n";
        let mut jsonl = String::new();
        // The first row's time, else now: the file's version record comes first in time.
        let first = kept
            .first()
            .and_then(|r| r.unix_time)
            .unwrap_or_else(unix_now);
        let mut tb = vec![super::tensorboard::header(first); log.members];
        for r in &kept {
            csv += &(csv_line(r) + "\n");
            jsonl += &(serde_json::to_string(r).expect("plain data") + "\n");
            if let Some(t) = tb.get_mut(r.member) {
                t.extend(tb_record(r));
            }
        }
        write_atomic(&log.csv, csv.as_bytes()).map_err(crate::files::named(&log.csv))?;
        write_atomic(&log.jsonl, jsonl.as_bytes()).map_err(crate::files::named(&log.jsonl))?;
        for (m, bytes) in tb.iter().enumerate() {
            let path = tb_file(dir, m, log.members);
            std::fs::create_dir_all(path.parent().expect("in tb/"))?;
            write_atomic(&path, bytes).map_err(crate::files::named(&path))?;
        }
        Ok((log, kept))
    }

    /// The rows of the first `epochs` epochs already written. A last line cut short by a
    /// kill is dropped; a missing file loses only its rows (said on stderr), never the run.
    fn kept(&self, epochs: u64) -> std::io::Result<Vec<EpochRow>> {
        if epochs == 0 {
            return Ok(Vec::new());
        }
        let text = match crate::files::read_text(&self.jsonl, METRICS_MAX) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                eprintln!(
                    "{} is missing: the rows of epochs 1..={epochs} are lost; the run goes on",
                    self.jsonl.display()
                );
                return Ok(Vec::new());
            }
            Err(e) => return Err(crate::files::named(&self.jsonl)(e)),
        };
        // A torn last row is the row of an epoch after the checkpoint.
        let rows = parse_rows(&text, &self.jsonl, true).map_err(std::io::Error::other)?;
        Ok(rows.into_iter().filter(|r| r.epoch <= epochs).collect())
    }

    /// Appends one row to every file.
    pub fn append(&mut self, r: &EpochRow) -> std::io::Result<()> {
        for (path, line) in [
            (&self.csv, csv_line(r)),
            (&self.jsonl, serde_json::to_string(r).expect("plain data")),
        ] {
            let named = crate::files::named(path);
            let mut f = crate::files::open_append(path).map_err(&named)?;
            writeln!(f, "{line}").map_err(&named)?;
            f.sync_data().map_err(&named)?;
        }
        if r.member < self.members {
            super::tensorboard::append(&tb_file(&self.dir, r.member, self.members), &tb_record(r))?;
        }
        Ok(())
    }
}

/// Writes a file through a fresh temporary and a rename (never through a planted link).
pub use crate::files::write_atomic;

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

/// Final AverageEpRet of one run: the AverageEpRet of its last epoch that had episodes
/// (`None` when none had).
pub fn final_avg_ep_ret(rows: &[EpochRow]) -> Option<f64> {
    rows.iter().rev().find_map(|r| r.avg_ep_ret)
}

/// The epochs [`windowed_avg_ep_ret`] averages over.
pub const AVG_EP_RET_WINDOW: usize = 100;

/// The mean AverageEpRet over a run's last (up to) [`AVG_EP_RET_WINDOW`] epochs that had
/// episodes (`None` when none had): with the default 20 epochs of a run, its whole course.
pub fn windowed_avg_ep_ret(rows: &[EpochRow]) -> Option<f64> {
    let v: Vec<f64> = rows.iter().filter_map(|r| r.avg_ep_ret).collect();
    let tail = &v[v.len().saturating_sub(AVG_EP_RET_WINDOW)..];
    (!tail.is_empty()).then(|| tail.iter().sum::<f64>() / tail.len() as f64)
}

/// Env steps at the end of the first epoch whose success rate reaches `level` (> 0 for "any").
pub fn steps_to(rows: &[EpochRow], level: f64) -> Option<u64> {
    rows.iter()
        .find(|r| {
            r.success_rate
                .is_some_and(|s| if level <= 0.0 { s > 0.0 } else { s >= level })
        })
        .map(|r| r.env_steps)
}
