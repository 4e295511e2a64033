//! The figures of `psac compare`: the learning curves (mean ± 95% CI over seeds) and the
//! evaluated joint curves.

use super::{mean_ci95, CompareArgs, Method, SeedResult};
use psac::train::eval::EvalReport;
use psac::train::metrics::EpochRow;

/// Mean ± CI band of a per-epoch quantity over seeds (epochs aligned by index).
fn band(seeds: &[SeedResult], f: fn(&EpochRow) -> Option<f64>, label: &str) -> psac::plot::Series {
    let epochs = seeds.iter().map(|s| s.rows.len()).min().unwrap_or(0);
    let mut s = psac::plot::Series {
        label: label.into(),
        ..Default::default()
    };
    for e in 0..epochs {
        let v: Vec<f64> = seeds.iter().filter_map(|r| f(&r.rows[e])).collect();
        if v.is_empty() {
            continue;
        }
        let x = seeds[0].rows[e].env_steps as f64;
        let (m, ci) = mean_ci95(&v);
        s.points.push((x, m));
        if ci.is_finite() {
            s.band.push((x, m - ci, m + ci));
        }
    }
    s
}

pub(super) fn figures(
    a: &CompareArgs,
    results: &[(Method, Vec<SeedResult>)],
    pso: &[SeedResult],
) -> Result<(), String> {
    use psac::plot::{panels_png, Panel};
    let label = |m: &Method| m.label.clone();
    let panel = |title: &str, y: &str, f: fn(&EpochRow) -> Option<f64>| Panel {
        title: title.into(),
        x_desc: "env steps".into(),
        y_desc: y.into(),
        series: results.iter().map(|(m, s)| band(s, f, &label(m))).collect(),
        // Rates live in [0, 1]: their confidence bands are cut there.
        y_clip: y.starts_with("fraction").then_some((0.0, 1.0)),
    };
    panels_png(
        &a.out.join("learning_curves.png"),
        &format!("Learning curves, mean ± 95% CI over {} seeds", a.seeds),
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
        a.preset,
    )?;
    // Joint curves of each method's evaluated trajectory (seed 0), as the paper's Fig. 9.
    let joint_panel = |name: &str, e: &EvalReport| Panel {
        title: format!("{name}: joint angles, seed 0 ({} steps)", e.path0.len() - 1),
        x_desc: "env step".into(),
        y_desc: "joint angle (rad)".into(),
        series: (0..psac::model::JOINTS)
            .map(|j| psac::plot::Series {
                label: format!("q{}", j + 1),
                points: e
                    .path0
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
    let mut panels = vec![joint_panel("PSO", &pso[0].eval)];
    for (m, s) in results {
        panels.push(joint_panel(&label(m), &s[0].eval));
    }
    panels_png(
        &a.out.join("joints.png"),
        "Evaluated trajectories (Fig. 9)",
        &panels,
        3,
        a.preset,
    )
}
