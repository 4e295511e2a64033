//! The figures of `psac compare`: the learning curves (mean ± 95% CI over seeds) and the
//! evaluated joint curves.

use super::mean_ci95;
use psac::model::JOINTS;
use psac::train::metrics::EpochRow;
use std::path::Path;

/// What the figures show of a comparison: per learning method its label and every seed's
/// metric rows; per method, PSO first, its label and its seed 0's evaluated joint path.
pub(super) struct Curves {
    /// (label, rows of each seed).
    pub learners: Vec<(String, Vec<Vec<EpochRow>>)>,
    /// (label, joint path, start included).
    pub paths: Vec<(String, Vec<[f64; JOINTS]>)>,
}

/// Mean ± CI band of a per-epoch quantity over seeds (epochs aligned by index).
fn band(
    seeds: &[Vec<EpochRow>],
    f: fn(&EpochRow) -> Option<f64>,
    label: &str,
) -> psac::plot::Series {
    let epochs = seeds.iter().map(Vec::len).min().unwrap_or(0);
    let mut s = psac::plot::Series {
        label: label.into(),
        ..Default::default()
    };
    for e in 0..epochs {
        let v: Vec<f64> = seeds.iter().filter_map(|r| f(&r[e])).collect();
        if v.is_empty() {
            continue;
        }
        let x = seeds[0][e].env_steps as f64;
        let (m, ci) = mean_ci95(&v);
        s.points.push((x, m));
        if ci.is_finite() {
            s.band.push((x, m - ci, m + ci));
        }
    }
    s
}

/// Writes `learning_curves.png` and `joints.png` (with their SVGs) into `out`.
pub(super) fn figures(out: &Path, preset: psac::plot::Preset, c: &Curves) -> Result<(), String> {
    use psac::plot::{panels_png, Panel};
    let seeds = c.learners.iter().map(|(_, s)| s.len()).max().unwrap_or(0);
    let panel = |title: &str, y: &str, f: fn(&EpochRow) -> Option<f64>| Panel {
        title: title.into(),
        x_desc: "env steps".into(),
        y_desc: y.into(),
        series: c.learners.iter().map(|(l, s)| band(s, f, l)).collect(),
        // Rates live in [0, 1]: their confidence bands are cut there.
        y_clip: y.starts_with("fraction").then_some((0.0, 1.0)),
    };
    panels_png(
        &out.join("learning_curves.png"),
        &format!("Learning curves, mean ± 95% CI over {seeds} seeds"),
        &[
            panel("AverageEpRet", "mean episode return", |r| r.avg_ep_ret),
            panel(
                "Success rate (training episodes)",
                "fraction of episodes",
                |r| r.success_rate,
            ),
            panel(
                "Collision rate (training episodes)",
                "fraction of episodes",
                |r| r.collision_rate,
            ),
        ],
        3,
        preset,
    )?;
    // Joint curves of each method's evaluated trajectory (seed 0), as the paper's Fig. 9.
    let joint_panel = |name: &str, path: &[[f64; JOINTS]]| Panel {
        title: format!(
            "{name}: joint angles, seed 0 ({} steps)",
            path.len().saturating_sub(1)
        ),
        x_desc: "env step".into(),
        y_desc: "joint angle (rad)".into(),
        series: (0..psac::model::JOINTS)
            .map(|j| psac::plot::Series {
                label: format!("q{}", j + 1),
                points: path
                    .iter()
                    .enumerate()
                    .map(|(k, q)| (k as f64, q[j]))
                    .collect(),
                band: Vec::new(),
                dots: Vec::new(),
            })
            .collect(),
        y_clip: None,
    };
    let panels: Vec<Panel> = c.paths.iter().map(|(l, p)| joint_panel(l, p)).collect();
    panels_png(
        &out.join("joints.png"),
        "Evaluated trajectories (Fig. 9)",
        &panels,
        3,
        preset,
    )
}

/// The figures of the comparison in `out` again, from its committed files alone (nothing is
/// trained or evaluated): each learner seed's `metrics.jsonl`, and seed 0's evaluated path
/// (`METHOD/seed-0/eval/trajectory.csv`, PSO's `pso/seed-0/trajectory.csv`), for `seeds`
/// seeds of `methods` (name, label).
pub(super) fn committed(
    out: &Path,
    seeds: usize,
    methods: &[(String, String)],
) -> Result<Curves, String> {
    let path_of = |file: &Path| -> Result<Vec<[f64; JOINTS]>, String> {
        let text = psac::files::read_text(file, psac::files::TEXT_MAX)
            .map_err(|e| format!("{}: {e}", file.display()))?;
        text.lines()
            .skip(1)
            .map(|line| {
                let v: Vec<f64> = line
                    .split(',')
                    .skip(1)
                    .take(JOINTS)
                    .map(str::parse)
                    .collect::<Result<_, _>>()
                    .map_err(|e| format!("{}: {e} in `{line}`", file.display()))?;
                <[f64; JOINTS]>::try_from(v)
                    .map_err(|_| format!("{}: a row of fewer than {JOINTS} joints", file.display()))
            })
            .collect()
    };
    let mut paths = vec![(
        "PSO".to_string(),
        path_of(&out.join("pso/seed-0/trajectory.csv"))?,
    )];
    let mut learners = Vec::new();
    for (name, label) in methods {
        let rows = (0..seeds)
            .map(|s| psac::train::metrics::read_rows(&out.join(name).join(format!("seed-{s}"))))
            .collect::<Result<Vec<_>, _>>()?;
        learners.push((label.clone(), rows));
        paths.push((
            label.clone(),
            path_of(&out.join(name).join("seed-0/eval/trajectory.csv"))?,
        ));
    }
    Ok(Curves { learners, paths })
}
