//! `DIR/episodes.csv`: one row per finished episode.

use super::*;

/// `DIR/episodes.csv`: one row per finished episode, as Stable-Baselines3's `Monitor` writes
/// its `monitor.csv` (a first line `#{"t_start": …, "env_id": "psac"}`, then the columns `r`,
/// `l`, `t`), with the env step, member, instance and outcome beside them. Written by the CPU
/// env (the device env keeps its episode statistics on the device as sums).
pub const EPISODES_FILE: &str = "episodes.csv";

/// One row of `episodes.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRow {
    /// Its return.
    pub r: f64,
    /// Its length (steps).
    pub l: u32,
    /// The run's wall seconds at the end of the epoch in which it ended.
    pub t: f64,
    /// The run's env steps (all instances) when it ended.
    pub env_step: u64,
    /// The member whose instance it was.
    pub member: usize,
    /// The instance, within its member's.
    pub instance: usize,
    /// How it ended: success, collision, out_of_range or timeout.
    pub outcome: String,
}

/// Opens `DIR/episodes.csv` for a run at `env_steps`: a fresh file (its `#` line and header)
/// when there is none, else the rows of episodes that ended after `env_steps` (written after
/// the last checkpoint by a run that was then killed) dropped, so that a resumed run
/// continues it with no gap and no duplicate.
pub fn open_episodes(dir: &Path, env_steps: u64) -> std::io::Result<()> {
    let path = dir.join(EPISODES_FILE);
    let named = crate::files::named(&path);
    let head = format!(
        "#{}\n{}\n",
        serde_json::json!({"t_start": unix_now(), "env_id": "psac"}),
        "r,l,t,env_step,member,instance,outcome"
    );
    let text = match crate::files::read_text(&path, METRICS_MAX) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => String::new(),
        Err(e) => return Err(named(e)),
    };
    let mut lines = text.lines();
    let kept = match (lines.next(), lines.next()) {
        (Some(first), Some(header)) if first.starts_with('#') => {
            let mut out = format!("{first}\n{header}\n");
            for l in lines {
                // A row cut short by a kill, or one from after the checkpoint, goes.
                let step = l.split(',').nth(3).and_then(|s| s.parse::<u64>().ok());
                if l.split(',').count() == 7 && step.is_some_and(|s| s <= env_steps) {
                    out += l;
                    out.push('\n');
                }
            }
            out
        }
        _ => head,
    };
    write_atomic(&path, kept.as_bytes()).map_err(named)
}

/// Appends `rows` to `DIR/episodes.csv` (opened by [`open_episodes`]) and flushes them.
pub fn append_episodes(dir: &Path, rows: &[EpisodeRow]) -> std::io::Result<()> {
    if rows.is_empty() {
        return Ok(());
    }
    let path = dir.join(EPISODES_FILE);
    let named = crate::files::named(&path);
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    for r in rows {
        w.serialize(r).expect("plain data");
    }
    let bytes = w.into_inner().expect("in memory");
    let mut f = crate::files::open_append(&path).map_err(&named)?;
    f.write_all(&bytes).map_err(&named)?;
    f.sync_data().map_err(named)
}

/// Reads `DIR/episodes.csv` back (its rows, after the `#` line).
pub fn read_episodes(dir: &Path) -> Result<Vec<EpisodeRow>, String> {
    let path = dir.join(EPISODES_FILE);
    let text = crate::files::read_text(&path, METRICS_MAX)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let body = text.split_once('\n').map_or("", |(_, rest)| rest);
    csv::Reader::from_reader(body.as_bytes())
        .deserialize()
        .map(|row| row.map_err(|e| format!("{}: {e}", path.display())))
        .collect()
}
