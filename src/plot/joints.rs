//! Joint angles against time, one curve per joint (the paper's Fig. 9).

use super::{ensure_font, err, legend, png_and_svg, range, tick_label, Preset};
use crate::model::JOINTS;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// Joint angles against time: `q[k]` at `t[k]`, one curve per joint.
pub fn joints_png(path: &Path, title: &str, t: &[f64], q: &[[f64; JOINTS]]) -> Result<(), String> {
    joints_png_over(path, title, "t (s)", t, q)
}

/// Joint angles against any abscissa (`x_desc` names it, with its unit).
pub fn joints_png_over(
    path: &Path,
    title: &str,
    x_desc: &str,
    t: &[f64],
    q: &[[f64; JOINTS]],
) -> Result<(), String> {
    ensure_font()?;
    png_and_svg!(path, (1000, 560), draw_joints(title, x_desc, t, q))
}

fn draw_joints<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    x_desc: &str,
    t: &[f64],
    q: &[[f64; JOINTS]],
) -> Result<(), String> {
    root.fill(&WHITE).map_err(err)?;
    let (w, _) = root.dim_in_pixel();
    let (plot, side) = root.split_horizontally(w - 90);
    let (lo, hi) = range(q.iter().flatten().copied());
    let t_max = t.last().copied().unwrap_or(1.0).max(1e-9);
    let mut chart = ChartBuilder::on(&plot)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(64)
        .build_cartesian_2d(0.0..t_max, lo..hi)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc("joint angle (rad)")
        .x_label_formatter(&tick_label(t_max))
        .y_label_formatter(&tick_label(hi - lo))
        .draw()
        .map_err(err)?;
    let mut entries = Vec::new();
    for j in 0..JOINTS {
        let color = Palette99::pick(j).to_rgba();
        chart
            .draw_series(LineSeries::new(
                t.iter().zip(q).map(|(&t, q)| (t, q[j])),
                color.stroke_width(2),
            ))
            .map_err(err)?;
        entries.push((format!("q{}", j + 1), color));
    }
    legend(&side, &entries, &Preset::Screen.look())
}
