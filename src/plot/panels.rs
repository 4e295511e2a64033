//! Panels of curves on a grid: learning curves, comparisons, sweeps.

use super::{ensure_font, err, legend, png_and_svg, range, tick_label, Look, Preset};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// The largest magnitude drawn: beyond it the axis span overflows (a metric of 1e308 made
/// the tick search spin); such values, like non-finite ones, are left out.
const PLOT_MAX: f64 = 1e300;

fn plottable(v: f64) -> bool {
    v.abs() <= PLOT_MAX
}

/// One curve of a panel: points, and optionally a band (x, low, high) drawn under it.
#[derive(Debug, Clone, Default)]
pub struct Series {
    /// Legend label.
    pub label: String,
    /// (x, y) points in order of x.
    pub points: Vec<(f64, f64)>,
    /// (x, low, high): a shaded interval (a confidence band).
    pub band: Vec<(f64, f64, f64)>,
    /// (x, y) points drawn as dots, unjoined (a scatter), in the series' colour.
    pub dots: Vec<(f64, f64)>,
}

/// One panel of a figure.
#[derive(Debug, Clone, Default)]
pub struct Panel {
    /// Caption.
    pub title: String,
    /// Abscissa label, with its unit.
    pub x_desc: String,
    /// Ordinate label, with its unit.
    pub y_desc: String,
    /// Curves.
    pub series: Vec<Series>,
    /// The range the quantity lives in (a rate: (0, 1)): bands, dots and the axis are cut
    /// to it.
    pub y_clip: Option<(f64, f64)>,
}

/// Panels on a grid of `cols` columns (at most the preset's), one figure (PNG and SVG).
/// Panels without data say so; each panel's legend sits at its right; a last row with fewer
/// panels shares its width among them (no empty cell).
pub fn panels_png(
    path: &Path,
    title: &str,
    panels: &[Panel],
    cols: usize,
    preset: Preset,
) -> Result<(), String> {
    ensure_font()?;
    let look = preset.look();
    let cols = cols.clamp(1, look.max_cols).min(panels.len().max(1));
    let rows = panels.len().div_ceil(cols).max(1);
    let (pw, ph) = look.panel;
    png_and_svg!(
        path,
        (pw * cols as u32, ph * rows as u32 + 2 * look.title),
        draw_panels(title, panels, (rows, cols), &look)
    )
}

/// The cells of `n` panels on `rows` × `cols`: each row split evenly among its panels.
fn cells<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    n: usize,
    (rows, cols): (usize, usize),
) -> Vec<DrawingArea<DB, Shift>> {
    let mut out = Vec::with_capacity(n);
    for (r, row) in area.split_evenly((rows, 1)).into_iter().enumerate() {
        let here = cols.min(n.saturating_sub(r * cols));
        if here > 0 {
            out.extend(row.split_evenly((1, here)));
        }
    }
    out
}

/// `panel`'s y clip as a function.
fn clip_of(panel: &Panel) -> impl Fn(f64) -> f64 + '_ {
    move |y: f64| match panel.y_clip {
        Some((lo, hi)) => y.clamp(lo, hi),
        None => y,
    }
}

/// The x and y ranges of `panel`'s plottable values (y clipped), if it has any.
fn extent(panel: &Panel) -> Option<((f64, f64), (f64, f64))> {
    let clip = clip_of(panel);
    let xs: Vec<f64> = panel
        .series
        .iter()
        .flat_map(|s| {
            s.points
                .iter()
                .map(|p| p.0)
                .chain(s.band.iter().map(|b| b.0))
                .chain(s.dots.iter().map(|p| p.0))
        })
        .filter(|&v| plottable(v))
        .collect();
    let ys: Vec<f64> = panel
        .series
        .iter()
        .flat_map(|s| {
            s.points
                .iter()
                .map(|p| p.1)
                .chain(s.band.iter().flat_map(|b| [b.1, b.2]))
                .chain(s.dots.iter().map(|p| p.1))
        })
        .filter(|&v| plottable(v))
        .map(clip)
        .collect();
    if xs.is_empty() || ys.is_empty() {
        return None;
    }
    let (x0, x1) = range(xs.into_iter());
    let (y0, y1) = match panel.y_clip {
        Some((lo, hi)) => (lo - 0.03 * (hi - lo), hi + 0.03 * (hi - lo)),
        None => range(ys.into_iter()),
    };
    Some(((x0, x1), (y0, y1)))
}

/// `panel`'s series on `chart`: bands, dots and curves; the legend's entries.
fn draw_series<DB: DrawingBackend>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    panel: &Panel,
    look: &Look,
) -> Result<Vec<(String, RGBAColor)>, String> {
    let clip = clip_of(panel);
    let mut entries = Vec::new();
    for (i, s) in panel.series.iter().enumerate() {
        let color = Palette99::pick(i).to_rgba();
        let band: Vec<(f64, f64, f64)> = s
            .band
            .iter()
            .filter(|b| plottable(b.0) && plottable(b.1) && plottable(b.2))
            .map(|&(x, lo, hi)| (x, clip(lo), clip(hi)))
            .collect();
        if !band.is_empty() {
            let mut poly: Vec<(f64, f64)> = band.iter().map(|b| (b.0, b.2)).collect();
            poly.extend(band.iter().rev().map(|b| (b.0, b.1)));
            chart
                .draw_series(std::iter::once(Polygon::new(poly, color.mix(0.2).filled())))
                .map_err(err)?;
        }
        let dots = s
            .dots
            .iter()
            .filter(|p| plottable(p.0) && plottable(p.1))
            .map(|&(x, y)| Circle::new((x, clip(y)), look.dot, color.filled()));
        chart.draw_series(dots).map_err(err)?;
        let pts: Vec<(f64, f64)> = s
            .points
            .iter()
            .filter(|p| plottable(p.0) && plottable(p.1))
            .map(|&(x, y)| (x, clip(y)))
            .collect();
        // A curve of one point (a one-epoch run) is a dot.
        if let [p] = pts[..] {
            chart
                .draw_series(std::iter::once(Circle::new(p, look.dot, color.filled())))
                .map_err(err)?;
        }
        chart
            .draw_series(LineSeries::new(pts, color.stroke_width(look.line)))
            .map_err(err)?;
        if !s.label.is_empty() {
            entries.push((s.label.clone(), color));
        }
    }
    Ok(entries)
}

fn draw_panels<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    panels: &[Panel],
    grid: (usize, usize),
    look: &Look,
) -> Result<(), String> {
    root.fill(&WHITE).map_err(err)?;
    let root = root
        .titled(title, ("sans-serif", look.title))
        .map_err(err)?;
    let text = look.text;
    let label_style = ("sans-serif", text).into_font();
    for (panel, cell) in panels.iter().zip(cells(&root, panels.len(), grid)) {
        let (w, _) = cell.dim_in_pixel();
        let labels: Vec<String> = panel.series.iter().map(|s| s.label.clone()).collect();
        // One curve needs no legend: the caption and the axis say what it is.
        let legend_w = if panel.series.len() > 1 {
            look.legend_width(&labels)
        } else {
            0
        };
        let (area, side) = cell.split_horizontally(w.saturating_sub(legend_w));
        let Some(((x0, x1), (y0, y1))) = extent(panel) else {
            area.draw(&Text::new(
                format!("{}: no data yet", panel.title),
                (20, 20),
                ("sans-serif", look.caption),
            ))
            .map_err(err)?;
            continue;
        };
        // Room for the tick labels: the y axis's longest, and as many x ticks as fit side by
        // side with a gap of two characters.
        let (fx, fy) = (tick_label(x1 - x0), tick_label(y1 - y0));
        let chars = |f: &dyn Fn(&f64) -> String, a: f64, b: f64| {
            [a, b, 0.5 * (a + b)]
                .iter()
                .map(|v| f(v).chars().count())
                .max()
                .unwrap_or(1)
        };
        let y_area = (chars(&fy, y0, y1) as f64 * look.char_w() + 1.8 * text as f64) as u32;
        let (aw, _) = area.dim_in_pixel();
        let x_ticks = ((aw.saturating_sub(y_area)) as f64
            / ((chars(&fx, x0, x1) + 2) as f64 * look.char_w()))
        .clamp(2.0, 10.0) as usize;
        let mut chart = ChartBuilder::on(&area)
            .caption(&panel.title, ("sans-serif", look.caption))
            .margin(text / 2 + 4)
            .x_label_area_size(3 * text + 2)
            .y_label_area_size(y_area)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(err)?;
        let mut mesh = chart.configure_mesh();
        mesh.x_desc(panel.x_desc.as_str())
            .y_desc(panel.y_desc.as_str())
            .x_labels(x_ticks)
            .label_style(label_style.clone())
            .axis_desc_style(label_style.clone())
            .x_label_formatter(&fx)
            .y_label_formatter(&fy);
        if !look.fine_grid {
            mesh.light_line_style(WHITE);
        }
        mesh.draw().map_err(err)?;
        let entries = draw_series(&mut chart, panel, look)?;
        if legend_w > 0 {
            legend(&side, &entries, look)?;
        }
    }
    Ok(())
}
