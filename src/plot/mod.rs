//! Figures, each written twice: a PNG and an SVG beside it (same name, `.svg`). Joint-angle
//! curves (the paper's Fig. 9), the arm's motion around the wires (Fig. 8, a 3-D projection
//! with the wires at their radius and the end-effector path), and panels of curves with
//! confidence bands. Legends sit outside the data. Text is drawn with DejaVu Sans, built into
//! the binary (`assets/fonts/`, its licence beside it), or the TrueType file `PSAC_FONT` names.

use crate::model::{Wire, JOINTS};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use std::sync::OnceLock;

/// DejaVu Sans (Bitstream Vera licence: `assets/fonts/DejaVuSans-LICENSE.txt`): the plots need
/// no system font.
static BUILT_IN_FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");

/// Registers the font once (`PSAC_FONT`'s file, else the built-in one); an error names the
/// file.
fn ensure_font() -> Result<(), String> {
    static FONT: OnceLock<Result<(), String>> = OnceLock::new();
    FONT.get_or_init(|| {
        let (bytes, name): (&'static [u8], String) = match std::env::var("PSAC_FONT") {
            Ok(path) => {
                let b = std::fs::read(&path)
                    .map_err(|e| format!("PSAC_FONT = {path}: cannot read it: {e}"))?;
                (
                    Box::leak(b.into_boxed_slice()),
                    format!("PSAC_FONT = {path}"),
                )
            }
            Err(_) => (BUILT_IN_FONT, "the built-in DejaVu Sans".into()),
        };
        plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
            .map_err(|_| format!("{name} is not a usable TrueType font"))
    })
    .clone()
}

fn err(e: impl std::fmt::Display) -> String {
    format!("plot: {e}")
}

/// The plotted interval of `values`: 5% of their span on each side, or, when they are all
/// (nearly) one value, ±5% of it (at least ±0.5), so that a one-epoch run gets round ticks.
fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    let size = lo.abs().max(hi.abs());
    let pad = if hi - lo > 1e-9 * size.max(1.0) {
        (hi - lo) * 0.05
    } else {
        (0.05 * size).max(0.5)
    };
    (lo - pad, hi + pad)
}

/// Tick labels with as many decimals as ticks about `span / 10` apart need (none for env
/// steps); a tick at zero is "0", never "-0.0".
fn tick_label(span: f64) -> impl Fn(&f64) -> String {
    let step = (span / 10.0).abs().max(f64::MIN_POSITIVE);
    let decimals = (-step.log10()).ceil().clamp(0.0, 6.0) as usize;
    move |v: &f64| {
        let v = if v.abs() < 1e-3 * step { 0.0 } else { *v };
        if v.abs() >= 1e6 {
            format!("{v:.2e}")
        } else {
            format!("{v:.decimals$}")
        }
    }
}

/// Draws a figure twice: as a PNG at `path` and as an SVG beside it.
macro_rules! png_and_svg {
    ($path:expr, $size:expr, $draw:ident ( $($arg:expr),* )) => {{
        let path: &Path = $path;
        let png = BitMapBackend::new(path, $size).into_drawing_area();
        $draw(&png, $($arg),*)?;
        png.present().map_err(err)?;
        let svg_path = path.with_extension("svg");
        let svg = SVGBackend::new(&svg_path, $size).into_drawing_area();
        $draw(&svg, $($arg),*)?;
        svg.present().map_err(err)
    }};
}

/// A legend in its own area: a line in each entry's colour and its label, one per row; what
/// does not fit is summed up in a last row.
fn legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[(String, RGBAColor)],
) -> Result<(), String> {
    let (w, h) = area.dim_in_pixel();
    // Labels too long for the area end in "…" (DejaVu Sans 14 px: about 7.5 px a character).
    let chars = ((w as f64 - 36.0) / 7.5).max(4.0) as usize;
    let cut = |l: &str| {
        if l.chars().count() > chars {
            l.chars().take(chars - 1).collect::<String>() + "…"
        } else {
            l.to_string()
        }
    };
    let row = 18i32;
    let fit = ((h as i32 - 40) / row).max(1) as usize;
    let shown = if entries.len() > fit {
        fit - 1
    } else {
        entries.len()
    };
    let font = ("sans-serif", 14).into_font();
    for (i, (label, color)) in entries.iter().take(shown).enumerate() {
        let y = 40 + i as i32 * row;
        area.draw(&PathElement::new(
            vec![(4, y), (26, y)],
            color.stroke_width(3),
        ))
        .map_err(err)?;
        area.draw(&Text::new(cut(label), (32, y - 7), font.clone()))
            .map_err(err)?;
    }
    if shown < entries.len() {
        area.draw(&Text::new(
            format!("... and {} more", entries.len() - shown),
            (32, 40 + shown as i32 * row - 7),
            font,
        ))
        .map_err(err)?;
    }
    Ok(())
}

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
    legend(&side, &entries)
}

/// The arm's colour at `shade` ∈ [0, 1] (blue at the first instant, red at the last).
fn shade_color(shade: f64) -> RGBColor {
    let shade = 0.25 + 0.75 * shade.clamp(0.0, 1.0);
    RGBColor(
        (40.0 + 200.0 * shade) as u8,
        (90.0 * (1.0 - shade)) as u8,
        (220.0 * (1.0 - shade)) as u8,
    )
}

/// What [`motion_png`] draws: the arm's joint origins p_0..p_6 at several instants (cm), the
/// instants themselves with their unit, the end-effector path, and the wires.
pub struct Motion<'a> {
    /// The arm at each instant.
    pub frames: &'a [[[f64; 3]; JOINTS + 1]],
    /// The instants of the frames.
    pub times: &'a [f64],
    /// Their name and unit (e.g. "t (s)", "env step").
    pub time_desc: &'a str,
    /// The end-effector path, every point.
    pub ee: &'a [[f64; 3]],
    /// The wires (drawn as cylinders of their radius).
    pub wires: &'a [Wire],
}

/// The arm's motion in 3-D (cm): its links at several instants, coloured by a colour bar of
/// the instants, the end-effector path, and the wires as cylinders of their radius.
pub fn motion_png(path: &Path, title: &str, m: &Motion) -> Result<(), String> {
    ensure_font()?;
    png_and_svg!(path, (1000, 800), draw_motion(title, m))
}

/// Axis ranges of one span, the longest of `ranges`, each centred on its own range: a 3-D
/// chart drawn in a cube is then to scale.
pub fn to_scale(ranges: [(f64, f64); 3]) -> [(f64, f64); 3] {
    let span = ranges.iter().map(|(lo, hi)| hi - lo).fold(0.0, f64::max);
    ranges.map(|(lo, hi)| (0.5 * (lo + hi) - 0.5 * span, 0.5 * (lo + hi) + 0.5 * span))
}

fn draw_motion<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    m: &Motion,
) -> Result<(), String> {
    root.fill(&WHITE).map_err(err)?;
    let (w, _) = root.dim_in_pixel();
    let (plot, side) = root.split_horizontally(w - 180);
    // The box: the arm, its path and the wires (cut to ±120 cm), a cube so that the figure is
    // to scale (the longest span on every axis, centred on each axis's own range): with a
    // range per axis a path 50 cm wide and 200 cm tall drew as a square and seemed to cross
    // the wires it passed.
    let bound = |i: usize| {
        range(
            m.frames.iter().flatten().chain(m.ee).map(|p| p[i]).chain(
                m.wires
                    .iter()
                    .flat_map(|w| [w.from[i], w.to[i]])
                    .map(|v| v.clamp(-120.0, 120.0)),
            ),
        )
    };
    let [(x0, x1), (y0, y1), (z0, z1)] = to_scale([bound(0), bound(1), bound(2)]);
    let mut chart = ChartBuilder::on(&plot)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .build_cartesian_3d(x0..x1, z0..z1, y0..y1)
        .map_err(err)?;
    chart.with_projection(|mut p| {
        p.pitch = 0.5;
        p.yaw = 0.7;
        p.scale = 0.8;
        p.into_matrix()
    });
    chart
        .configure_axes()
        .x_labels(5)
        .y_labels(5)
        .z_labels(5)
        .x_formatter(&tick_label(x1 - x0))
        .y_formatter(&tick_label(z1 - z0))
        .z_formatter(&tick_label(y1 - y0))
        .draw()
        .map_err(err)?;
    // Axis names beyond the far end of each axis (plot coordinates are (x, z, y): z is up).
    let name = ("sans-serif", 16).into_font();
    for (label, at) in [
        ("x (cm)", (x1 + 0.08 * (x1 - x0), z0, y0)),
        ("z (cm)", (x0, z1 + 0.05 * (z1 - z0), y0)),
        ("y (cm)", (x0, z0, y1 + 0.2 * (y1 - y0))),
    ] {
        chart
            .draw_series(std::iter::once(Text::new(label, at, name.clone())))
            .map_err(err)?;
    }
    let inside = |p: &[f64; 3]| {
        p[0] >= x0 && p[0] <= x1 && p[1] >= y0 && p[1] <= y1 && p[2] >= z0 && p[2] <= z1
    };
    let plot_pt = |p: [f64; 3]| (p[0], p[2], p[1]);
    // The wires: the axis, 8 generators of the cylinder at radius r_O, and rings along it.
    let grey = RGBColor(150, 150, 150);
    for w in m.wires {
        let a = w.from;
        let d = [w.to[0] - a[0], w.to[1] - a[1], w.to[2] - a[2]];
        let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let at = |s: f64, off: [f64; 3]| -> [f64; 3] {
            std::array::from_fn(|i| a[i] + s * d[i] + off[i])
        };
        let (u, v) = perpendicular(d);
        let ring = |k: usize| -> [f64; 3] {
            let th = k as f64 * std::f64::consts::TAU / 8.0;
            std::array::from_fn(|i| w.radius * (th.cos() * u[i] + th.sin() * v[i]))
        };
        let samples = 400;
        let line = |off: [f64; 3]| -> Vec<(f64, f64, f64)> {
            (0..=samples)
                .map(|i| at(i as f64 / samples as f64, off))
                .filter(inside)
                .map(plot_pt)
                .collect()
        };
        if len > 0.0 && w.radius > 0.0 {
            for k in 0..8 {
                chart
                    .draw_series(LineSeries::new(line(ring(k)), grey.stroke_width(1)))
                    .map_err(err)?;
            }
            let rings = ((len / (4.0 * w.radius)).ceil() as usize).clamp(2, 400);
            for i in 0..=rings {
                let s = i as f64 / rings as f64;
                let pts: Vec<[f64; 3]> = (0..=8).map(|k| at(s, ring(k % 8))).collect();
                if pts.iter().all(inside) {
                    chart
                        .draw_series(LineSeries::new(
                            pts.into_iter().map(plot_pt),
                            grey.stroke_width(1),
                        ))
                        .map_err(err)?;
                }
            }
        }
        chart
            .draw_series(LineSeries::new(line([0.0; 3]), BLACK.stroke_width(2)))
            .map_err(err)?;
    }
    // The end-effector path.
    let path_color = RGBColor(0, 140, 60);
    chart
        .draw_series(LineSeries::new(
            m.ee.iter().copied().map(plot_pt),
            path_color.stroke_width(2),
        ))
        .map_err(err)?;
    // The arm at each instant.
    let n = m.frames.len().max(2);
    for (k, f) in m.frames.iter().enumerate() {
        let color = shade_color(k as f64 / (n - 1) as f64);
        chart
            .draw_series(LineSeries::new(
                f.iter().copied().map(plot_pt),
                color.stroke_width(3),
            ))
            .map_err(err)?;
        chart
            .draw_series(
                f.iter()
                    .map(|&p| Circle::new(plot_pt(p), 3, color.filled())),
            )
            .map_err(err)?;
    }
    // Beside the plot: what the lines are, and the colour bar of the instants.
    let (legend_area, bar_area) = side.split_vertically(130);
    legend(
        &legend_area,
        &[
            ("end-effector path".into(), path_color.to_rgba()),
            ("wire axis".into(), BLACK.to_rgba()),
            ("wire surface (r_O)".into(), grey.to_rgba()),
        ],
    )?;
    let font = ("sans-serif", 14).into_font();
    bar_area
        .draw(&Text::new(
            format!("arm at {}", m.time_desc),
            (4, 6),
            font.clone(),
        ))
        .map_err(err)?;
    let (top, height) = (36i32, 300i32);
    for y in 0..height {
        bar_area
            .draw(&Rectangle::new(
                [(10, top + y), (34, top + y + 1)],
                shade_color(y as f64 / (height - 1) as f64).filled(),
            ))
            .map_err(err)?;
    }
    bar_area
        .draw(&Rectangle::new([(10, top), (34, top + height)], BLACK))
        .map_err(err)?;
    let span = m.times.last().copied().unwrap_or(1.0) - m.times.first().copied().unwrap_or(0.0);
    let label = tick_label(span);
    for (i, t) in m.times.iter().enumerate() {
        let y = top + (i as f64 / (n - 1) as f64 * (height - 1) as f64) as i32;
        bar_area
            .draw(&PathElement::new(vec![(34, y), (40, y)], BLACK))
            .map_err(err)?;
        bar_area
            .draw(&Text::new(label(t), (44, y - 7), font.clone()))
            .map_err(err)?;
    }
    Ok(())
}

/// Two unit vectors perpendicular to `d` and to each other (any such pair when `d` is zero).
fn perpendicular(d: [f64; 3]) -> ([f64; 3], [f64; 3]) {
    let norm = |v: [f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    let unit = |v: [f64; 3]| {
        let n = norm(v);
        [v[0] / n, v[1] / n, v[2] / n]
    };
    let d = if norm(d) > 0.0 {
        unit(d)
    } else {
        [0.0, 0.0, 1.0]
    };
    let a = if d[0].abs() < 0.9 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let u = unit(cross(d, a));
    (u, cross(d, u))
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

/// Panels on a grid of `cols` columns, one figure (PNG and SVG). Panels without data say so;
/// each panel's legend sits at its right.
pub fn panels_png(path: &Path, title: &str, panels: &[Panel], cols: usize) -> Result<(), String> {
    ensure_font()?;
    let cols = cols.max(1);
    let rows = panels.len().div_ceil(cols);
    png_and_svg!(
        path,
        (880 * cols as u32, 420 * rows as u32 + 40),
        draw_panels(title, panels, (rows, cols))
    )
}

fn draw_panels<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    panels: &[Panel],
    grid: (usize, usize),
) -> Result<(), String> {
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled(title, ("sans-serif", 26)).map_err(err)?;
    let areas = root.split_evenly(grid);
    for (panel, cell) in panels.iter().zip(areas.iter()) {
        let (w, _) = cell.dim_in_pixel();
        let (area, side) = cell.split_horizontally(w.saturating_sub(240));
        let clip = |y: f64| match panel.y_clip {
            Some((lo, hi)) => y.clamp(lo, hi),
            None => y,
        };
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
            .filter(|v| v.is_finite())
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
            .filter(|v| v.is_finite())
            .map(clip)
            .collect();
        if xs.is_empty() || ys.is_empty() {
            area.draw(&Text::new(
                format!("{}: no data yet", panel.title),
                (20, 20),
                ("sans-serif", 18),
            ))
            .map_err(err)?;
            continue;
        }
        let (x0, x1) = range(xs.into_iter());
        let (y0, y1) = match panel.y_clip {
            Some((lo, hi)) => (lo - 0.03 * (hi - lo), hi + 0.03 * (hi - lo)),
            None => range(ys.into_iter()),
        };
        let mut chart = ChartBuilder::on(&area)
            .caption(&panel.title, ("sans-serif", 20))
            .margin(10)
            .x_label_area_size(44)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc(panel.x_desc.as_str())
            .y_desc(panel.y_desc.as_str())
            .x_label_formatter(&tick_label(x1 - x0))
            .y_label_formatter(&tick_label(y1 - y0))
            .draw()
            .map_err(err)?;
        let mut entries = Vec::new();
        for (i, s) in panel.series.iter().enumerate() {
            let color = Palette99::pick(i).to_rgba();
            let band: Vec<(f64, f64, f64)> = s
                .band
                .iter()
                .filter(|b| b.1.is_finite() && b.2.is_finite())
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
                .filter(|p| p.0.is_finite() && p.1.is_finite())
                .map(|&(x, y)| Circle::new((x, clip(y)), 4, color.filled()));
            chart.draw_series(dots).map_err(err)?;
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .filter(|p| p.1.is_finite())
                .map(|&(x, y)| (x, clip(y)))
                .collect();
            // A curve of one point (a one-epoch run) is a dot.
            if let [p] = pts[..] {
                chart
                    .draw_series(std::iter::once(Circle::new(p, 4, color.filled())))
                    .map_err(err)?;
            }
            chart
                .draw_series(LineSeries::new(pts, color.stroke_width(2)))
                .map_err(err)?;
            if !s.label.is_empty() {
                entries.push((s.label.clone(), color));
            }
        }
        legend(&side, &entries)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests;
