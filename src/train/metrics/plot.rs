//! `psac plot DIR`: a run's learning curves.

use super::*;

/// A batched run's member labels (a JSON list of strings, one per member: a sweep writes
/// each member's varied keys), used by `psac plot` for the legends.
pub const MEMBER_LABELS: &str = "members.json";

/// `psac plot DIR`: the learning curves of `DIR/metrics.jsonl` as `DIR/learning_curves.png`
/// (and `.svg`). One learner: every statistic. Several (a batched sweep): one curve per member
/// in each of AverageEpRet, success rate, Q loss and α, labelled by `DIR/members.json` when
/// present.
/// The rows `psac plot` draws: `DIR/metrics.jsonl` read and checked (at least one epoch, and
/// member ids that each have rows).
pub fn plot_rows(dir: &Path) -> Result<Vec<EpochRow>, String> {
    let rows = read_rows(dir)?;
    if rows.is_empty() {
        return Err(format!("{}: no epochs in metrics.jsonl yet", dir.display()));
    }
    let members = rows.iter().map(|r| r.member).max().unwrap_or(0) as u64 + 1;
    // Every member has rows: an id beyond the row count is a damaged or forged file (a curve
    // per id up to 1e9 would fill memory).
    if members > rows.len() as u64 {
        return Err(format!(
            "{}: member {} in a file of {} rows (members are numbered 0, 1, ... and each has \
             rows): not a psac metrics file",
            dir.join("metrics.jsonl").display(),
            members - 1,
            rows.len()
        ));
    }
    Ok(rows)
}

/// Draws `rows` ([`plot_rows`]) as `DIR/learning_curves.png` (and `.svg`).
pub fn plot_run(
    dir: &Path,
    rows: &[EpochRow],
    preset: crate::plot::Preset,
) -> Result<PathBuf, String> {
    use crate::plot::{panels_png, Panel, Series};
    let members = rows.iter().map(|r| r.member).max().unwrap_or(0) + 1;

    let labels: Vec<String> = crate::files::read_regular(&dir.join(MEMBER_LABELS), 16 << 20)
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok())
        .filter(|l: &Vec<String>| l.len() == members)
        .unwrap_or_else(|| (0..members).map(|m| format!("member {m}")).collect());
    let series = |label: String, m: usize, f: fn(&EpochRow) -> Option<f64>| Series {
        label,
        points: rows
            .iter()
            .filter(|r| r.member == m)
            .filter_map(|r| f(r).map(|y| (r.env_steps as f64, y)))
            .collect(),
        ..Default::default()
    };
    let rate = Some((0.0, 1.0));
    let panel = |title: &str, y: &str, y_clip, curves: &[Column]| Panel {
        title: title.into(),
        x_desc: "env steps".into(),
        y_desc: y.into(),
        series: (0..members)
            .flat_map(|m| curves.iter().map(move |(l, f)| (m, *l, *f)))
            .map(|(m, l, f)| {
                let label = if members > 1 {
                    labels[m].clone()
                } else {
                    l.to_string()
                };
                series(label, m, f)
            })
            .collect(),
        y_clip,
    };
    let ret: Column = ("AverageEpRet", |r| r.avg_ep_ret);
    let success: Column = ("success", |r| r.success_rate);
    let q: Column = ("Q loss", |r| r.q_loss);
    let alpha: Column = ("α", |r| r.alpha);
    let panels = if members > 1 {
        vec![
            panel("AverageEpRet", "mean episode return", None, &[ret]),
            panel("Success rate", "fraction of episodes", rate, &[success]),
            panel("Critic loss", "Q loss (MSE)", None, &[q]),
            panel("Temperature α", "α", None, &[alpha]),
        ]
    } else {
        let mut p = vec![
            panel("AverageEpRet", "mean episode return", None, &[ret]),
            panel(
                "How episodes end",
                "fraction of episodes",
                rate,
                &[
                    success,
                    ("collision", |r| r.collision_rate),
                    ("out of range", |r| r.out_of_range_rate),
                    ("time-out", |r| r.timeout_rate),
                ],
            ),
            // One quantity per axis: π loss (about −1) would be flat on Q loss's (hundreds),
            // α (about 0.005) on entropy's (about −6).
            panel("Critic loss", "Q loss (MSE)", None, &[q]),
            panel("Actor loss", "π loss", None, &[("π loss", |r| r.pi_loss)]),
            panel("Temperature α", "α", None, &[alpha]),
            panel(
                "Policy entropy",
                "entropy (nats)",
                None,
                &[("entropy", |r| r.entropy)],
            ),
        ];
        if rows.iter().any(|r| r.eval_success_rate.is_some()) {
            p.push(panel(
                "Evaluation (deterministic policy)",
                "success rate",
                rate,
                &[("eval success", |r| r.eval_success_rate)],
            ));
        }
        p
    };
    let out = dir.join("learning_curves.png");
    panels_png(
        &out,
        &format!("{}: learning curves", dir.display()),
        &panels,
        2,
        preset,
    )?;
    Ok(out)
}
