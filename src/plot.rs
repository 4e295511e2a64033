//! PNG figures: joint-angle curves (the paper's Fig. 9) and the arm's motion around the wires
//! (Fig. 8, a 3-D projection). Text is drawn with a system TrueType font (DejaVu Sans from
//! Debian's `fonts-dejavu-core`, or the file `PSAC_FONT` names).

use crate::model::{Wire, JOINTS};
use plotters::prelude::*;
use std::path::Path;
use std::sync::OnceLock;

const FONT_PATHS: [&str; 4] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/Library/Fonts/Arial.ttf",
];

/// Registers the font once; an error names what to install.
fn ensure_font() -> Result<(), String> {
    static FONT: OnceLock<Result<(), String>> = OnceLock::new();
    FONT.get_or_init(|| {
        let candidates: Vec<String> = std::env::var("PSAC_FONT")
            .into_iter()
            .chain(FONT_PATHS.iter().map(|s| s.to_string()))
            .collect();
        let path = candidates
            .iter()
            .find(|p| Path::new(p).is_file())
            .ok_or_else(|| {
                format!(
                    "no TrueType font for the plots: install fonts-dejavu-core (apt-get install \
                     fonts-dejavu-core) or set PSAC_FONT to a .ttf file; looked in {}",
                    candidates.join(", ")
                )
            })?;
        let bytes = std::fs::read(path).map_err(|e| format!("cannot read font {path}: {e}"))?;
        plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            Box::leak(bytes.into_boxed_slice()),
        )
        .map_err(|_| format!("{path} is not a usable TrueType font"))
    })
    .clone()
}

fn err(e: impl std::fmt::Display) -> String {
    format!("plot: {e}")
}

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    let pad = ((hi - lo) * 0.05).max(1e-3);
    (lo - pad, hi + pad)
}

/// Joint angles against time: `q[k]` at `t[k]`, one curve per joint.
pub fn joints_png(path: &Path, title: &str, t: &[f64], q: &[[f64; JOINTS]]) -> Result<(), String> {
    joints_png_over(path, title, "t (s)", t, q)
}

/// Joint angles against any abscissa (`x_desc` names it).
pub fn joints_png_over(
    path: &Path,
    title: &str,
    x_desc: &str,
    t: &[f64],
    q: &[[f64; JOINTS]],
) -> Result<(), String> {
    ensure_font()?;
    let root = BitMapBackend::new(path, (900, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let (lo, hi) = range(q.iter().flatten().copied());
    let t_max = t.last().copied().unwrap_or(1.0).max(1e-9);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t_max, lo..hi)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc("joint angle (rad)")
        .draw()
        .map_err(err)?;
    for j in 0..JOINTS {
        let color = Palette99::pick(j).to_rgba();
        chart
            .draw_series(LineSeries::new(
                t.iter().zip(q).map(|(&t, q)| (t, q[j])),
                color.stroke_width(2),
            ))
            .map_err(err)?
            .label(format!("q{}", j + 1))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(err)?;
    root.present().map_err(err)
}

/// The arm's links (joint origins p_0..p_6) at several instants, and the wires, in 3-D.
pub fn motion_png(
    path: &Path,
    title: &str,
    frames: &[[[f64; 3]; JOINTS + 1]],
    wires: &[Wire],
) -> Result<(), String> {
    ensure_font()?;
    let root = BitMapBackend::new(path, (900, 800)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let pts = frames.iter().flatten();
    let (x0, x1) = range(
        pts.clone().map(|p| p[0]).chain(
            wires
                .iter()
                .flat_map(|w| [w.from[0], w.to[0]])
                .map(|x| x.clamp(-120.0, 120.0)),
        ),
    );
    let (y0, y1) = range(
        pts.clone().map(|p| p[1]).chain(
            wires
                .iter()
                .flat_map(|w| [w.from[1], w.to[1]])
                .map(|y| y.clamp(-120.0, 120.0)),
        ),
    );
    let (z0, z1) = range(
        pts.map(|p| p[2]).chain(
            wires
                .iter()
                .flat_map(|w| [w.from[2], w.to[2]])
                .map(|z| z.clamp(-120.0, 120.0)),
        ),
    );
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .build_cartesian_3d(x0..x1, z0..z1, y0..y1)
        .map_err(err)?;
    chart.with_projection(|mut p| {
        p.pitch = 0.5;
        p.yaw = 0.7;
        p.scale = 0.85;
        p.into_matrix()
    });
    chart
        .configure_axes()
        .x_labels(5)
        .y_labels(5)
        .z_labels(5)
        .draw()
        .map_err(err)?;
    // Plot coordinates are (x, z, y) so that the base z axis points up.
    let n = frames.len().max(2);
    for (k, f) in frames.iter().enumerate() {
        let shade = 0.25 + 0.75 * k as f64 / (n - 1) as f64;
        let color = RGBColor(
            (40.0 + 200.0 * shade) as u8,
            (90.0 * (1.0 - shade)) as u8,
            (220.0 * (1.0 - shade)) as u8,
        );
        chart
            .draw_series(LineSeries::new(
                f.iter().map(|p| (p[0], p[2], p[1])),
                color.stroke_width(3),
            ))
            .map_err(err)?;
        chart
            .draw_series(
                f.iter()
                    .map(|p| Circle::new((p[0], p[2], p[1]), 3, color.filled())),
            )
            .map_err(err)?;
    }
    for w in wires {
        let clip = |a: [f64; 3], b: [f64; 3]| -> Vec<(f64, f64, f64)> {
            // Sample the wire and keep what lies inside the plotted box.
            (0..=200)
                .map(|i| {
                    let s = i as f64 / 200.0;
                    [
                        a[0] + s * (b[0] - a[0]),
                        a[1] + s * (b[1] - a[1]),
                        a[2] + s * (b[2] - a[2]),
                    ]
                })
                .filter(|p| {
                    p[0] >= x0 && p[0] <= x1 && p[1] >= y0 && p[1] <= y1 && p[2] >= z0 && p[2] <= z1
                })
                .map(|p| (p[0], p[2], p[1]))
                .collect()
        };
        chart
            .draw_series(LineSeries::new(clip(w.from, w.to), BLACK.stroke_width(4)))
            .map_err(err)?;
    }
    root.present().map_err(err)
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
    /// Abscissa label.
    pub x_desc: String,
    /// Ordinate label.
    pub y_desc: String,
    /// Curves.
    pub series: Vec<Series>,
}

/// Panels on a grid of `cols` columns, one PNG. Panels without data say so.
pub fn panels_png(path: &Path, title: &str, panels: &[Panel], cols: usize) -> Result<(), String> {
    ensure_font()?;
    let rows = panels.len().div_ceil(cols.max(1));
    let root =
        BitMapBackend::new(path, (640 * cols as u32, 420 * rows as u32 + 40)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled(title, ("sans-serif", 26)).map_err(err)?;
    let areas = root.split_evenly((rows, cols));
    for (panel, area) in panels.iter().zip(areas.iter()) {
        let finite = |v: f64| v.is_finite();
        let xs = panel
            .series
            .iter()
            .flat_map(|s| {
                s.points
                    .iter()
                    .map(|p| p.0)
                    .chain(s.band.iter().map(|b| b.0))
                    .chain(s.dots.iter().map(|p| p.0))
            })
            .filter(|&v| finite(v));
        let ys = panel.series.iter().flat_map(|s| {
            s.points
                .iter()
                .map(|p| p.1)
                .chain(s.band.iter().flat_map(|b| [b.1, b.2]))
                .chain(s.dots.iter().map(|p| p.1))
        });
        let xs: Vec<f64> = xs.collect();
        let ys: Vec<f64> = ys.filter(|&v| finite(v)).collect();
        if xs.is_empty() || ys.is_empty() {
            area.draw(&Text::new(
                format!("{}: no data", panel.title),
                (20, 20),
                ("sans-serif", 18),
            ))
            .map_err(err)?;
            continue;
        }
        let (x0, x1) = range(xs.into_iter());
        let (y0, y1) = range(ys.into_iter());
        let mut chart = ChartBuilder::on(area)
            .caption(&panel.title, ("sans-serif", 20))
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(64)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc(panel.x_desc.as_str())
            .y_desc(panel.y_desc.as_str())
            .draw()
            .map_err(err)?;
        for (i, s) in panel.series.iter().enumerate() {
            let color = Palette99::pick(i).to_rgba();
            if !s.band.is_empty() {
                let mut poly: Vec<(f64, f64)> = s.band.iter().map(|b| (b.0, b.2)).collect();
                poly.extend(s.band.iter().rev().map(|b| (b.0, b.1)));
                chart
                    .draw_series(std::iter::once(Polygon::new(poly, color.mix(0.2).filled())))
                    .map_err(err)?;
            }
            let dots = s
                .dots
                .iter()
                .copied()
                .filter(|p| finite(p.0) && finite(p.1));
            chart
                .draw_series(dots.map(|p| Circle::new(p, 4, color.filled())))
                .map_err(err)?;
            let pts: Vec<(f64, f64)> = s.points.iter().copied().filter(|p| finite(p.1)).collect();
            chart
                .draw_series(LineSeries::new(pts, color.stroke_width(2)))
                .map_err(err)?
                .label(s.label.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                });
        }
        if panel.series.iter().any(|s| !s.label.is_empty()) {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(err)?;
        }
    }
    root.present().map_err(err)
}
