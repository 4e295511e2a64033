//! The arm's motion around the wires (the paper's Fig. 8), all to scale: a 3-D view and two
//! orthogonal projections (top, x–y, and front, x–z) in `motion.png` / `.svg`, the arm at 8
//! instants coloured by a colour bar of them; and `motion.gif`, the episode in motion, its
//! links drawn as capsules of radius r_L and the wires at r_O in the projections.

use super::{ensure_font, err, legend, png_and_svg, range, tick_label, Preset};
use crate::model::{Wire, JOINTS};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

mod key;
use key::{draw_key, perpendicular};

/// The arm's joint origins p_0..p_6 (cm).
pub type Pose = [[f64; 3]; JOINTS + 1];

/// What [`motion_figures`] draws: the arm at every sample of a motion, the instants of the
/// samples with their unit, the wires and the links' radius.
pub struct Motion<'a> {
    /// The arm at each sample (its last point, p_6, traces the end-effector path).
    pub arm: &'a [Pose],
    /// The instant of each sample.
    pub times: &'a [f64],
    /// Their name and unit (e.g. "t (s)", "env step").
    pub time_desc: &'a str,
    /// The wires (drawn at their radius).
    pub wires: &'a [Wire],
    /// The links' capsule radius r_L (cm).
    pub link_radius: f64,
}

/// The arm postures `motion.png` shows.
const INSTANTS: usize = 8;
/// The most frames of `motion.gif`, and how long each shows (ms).
const GIF_FRAMES: usize = 48;
const GIF_DELAY_MS: u32 = 80;
/// Frames the last posture is held for.
const GIF_HOLD: usize = 8;

/// Writes `motion.png` (and `.svg`) and `motion.gif` into `dir`: the title names the motion
/// (e.g. "P-SAC policy, episode 0").
pub fn motion_figures(dir: &Path, title: &str, m: &Motion) -> Result<(), String> {
    ensure_font()?;
    if m.arm.is_empty() || m.arm.len() != m.times.len() {
        return Err(format!(
            "plot: a motion needs one instant per sample ({} samples, {} instants)",
            m.arm.len(),
            m.times.len()
        ));
    }
    let n = m.arm.len();
    let shown: Vec<usize> = (0..INSTANTS)
        .map(|k| k * (n - 1) / (INSTANTS - 1))
        .collect();
    let still = Scene {
        title: format!("{title}: the arm at {INSTANTS} instants"),
        shown,
        upto: n - 1,
        bar: true,
    };
    png_and_svg!(&dir.join("motion.png"), (1500, 820), draw_scene(m, &still))?;
    // The animation: the arm at up to GIF_FRAMES samples, the path so far.
    let frames = n.min(GIF_FRAMES);
    crate::files::render_to(&dir.join("motion.gif"), |tmp| {
        let gif = BitMapBackend::gif(tmp, (1100, 520), GIF_DELAY_MS)
            .map_err(err)?
            .into_drawing_area();
        for f in 0..frames + GIF_HOLD {
            let k = f.min(frames - 1) * (n - 1) / (frames - 1).max(1);
            let scene = Scene {
                title: format!("{title}: {}", instant(m, k)),
                shown: vec![k],
                upto: k,
                bar: false,
            };
            draw_scene(&gif, m, &scene)?;
            gif.present().map_err(err)?;
        }
        Ok(())
    })
}

/// Sample `k`'s instant as "t 1.20 s" or "env step 12" (from [`Motion::time_desc`]).
fn instant(m: &Motion, k: usize) -> String {
    let (name, unit) = match m.time_desc.split_once(" (") {
        Some((name, unit)) => (name, format!(" {}", unit.trim_end_matches(')'))),
        None => (m.time_desc, String::new()),
    };
    let value = tick_label(m.times[m.times.len() - 1] - m.times[0])(&m.times[k]);
    format!("{name} {value}{unit}")
}

/// Axis ranges of one span, the longest of `ranges`, each centred on its own range: a 3-D
/// chart drawn in a cube is then to scale.
pub fn to_scale(ranges: [(f64, f64); 3]) -> [(f64, f64); 3] {
    let span = ranges.iter().map(|(lo, hi)| hi - lo).fold(0.0, f64::max);
    ranges.map(|(lo, hi)| (0.5 * (lo + hi) - 0.5 * span, 0.5 * (lo + hi) + 0.5 * span))
}

/// `(lo, hi)` on each of two axes widened (never narrowed) about their middles so that one
/// unit is as long on both in a plotting area of `px` pixels: returns the ranges and the
/// pixels per unit.
pub fn equal_aspect(a: (f64, f64), b: (f64, f64), px: (u32, u32)) -> [(f64, f64); 2] {
    let (w, h) = (px.0.max(1) as f64, px.1.max(1) as f64);
    let scale = (w / (a.1 - a.0)).min(h / (b.1 - b.0));
    let widen = |(lo, hi): (f64, f64), len: f64| {
        let mid = 0.5 * (lo + hi);
        (mid - 0.5 * len / scale, mid + 0.5 * len / scale)
    };
    [widen(a, w), widen(b, h)]
}

/// One picture of the motion: the arm at the samples `shown`, the end-effector path up to
/// sample `upto`, and (`bar`) the colour bar of the shown instants.
struct Scene {
    title: String,
    shown: Vec<usize>,
    upto: usize,
    bar: bool,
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

const PATH_COLOR: RGBColor = RGBColor(0, 140, 60);
const WIRE_SURFACE: RGBColor = RGBColor(150, 150, 150);
const WIRE_BAND: RGBColor = RGBColor(205, 205, 205);

/// The box every view shows (cm): where the arm moves, padded by a fifth of its extent, the
/// link radius and 5 cm (the wires are cut to it: what they do far from the arm does not
/// matter), as a cube (the longest span on every axis, centred on each axis's own range) so
/// that every view is to scale.
fn view_box(m: &Motion) -> [(f64, f64); 3] {
    let extent = [0, 1, 2].map(|i| range(m.arm.iter().flatten().map(|p| p[i])));
    let span = extent.iter().map(|(lo, hi)| hi - lo).fold(0.0, f64::max);
    let pad = 0.2 * span + m.link_radius + 5.0;
    to_scale(extent.map(|(lo, hi)| (lo - pad, hi + pad)))
}

fn draw_scene<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    m: &Motion,
    s: &Scene,
) -> Result<(), String> {
    root.fill(&WHITE).map_err(err)?;
    let (w, h) = root.dim_in_pixel();
    let root = root
        .titled(&s.title, ("sans-serif", if h > 600 { 24 } else { 20 }))
        .map_err(err)?;
    let side_w = if s.bar { 200 } else { 0 };
    let (views, side) = root.split_horizontally(w - side_w);
    let (vw, _) = views.dim_in_pixel();
    let (three, flat) = views.split_horizontally(vw * 52 / 100);
    let bx = view_box(m);
    draw_3d(&three, m, s, bx)?;
    let (top, front) = if s.bar {
        let (_, fh) = flat.dim_in_pixel();
        flat.split_vertically(fh / 2)
    } else {
        let (fw, _) = flat.dim_in_pixel();
        flat.split_horizontally(fw / 2)
    };
    draw_projection(&top, m, s, bx, (0, 1), "top view (x–y)")?;
    draw_projection(&front, m, s, bx, (0, 2), "front view (x–z)")?;
    if s.bar {
        draw_key(&side, m, s)?;
    }
    Ok(())
}

/// The shade of sample `k` among the shown ones.
fn shade_of(m: &Motion, k: usize) -> RGBColor {
    shade_color(k as f64 / (m.arm.len() - 1).max(1) as f64)
}

fn draw_3d<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    m: &Motion,
    s: &Scene,
    [(x0, x1), (y0, y1), (z0, z1)]: [(f64, f64); 3],
) -> Result<(), String> {
    let mut chart = ChartBuilder::on(area)
        .margin(12)
        .build_cartesian_3d(x0..x1, z0..z1, y0..y1)
        .map_err(err)?;
    chart.with_projection(|mut p| {
        p.pitch = 0.5;
        p.yaw = 0.7;
        p.scale = 0.75;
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
    for w in m.wires {
        // Its part in the box (grown by its radius, for the surface), sampled below.
        let grow = |v: f64, s: f64| v + s * w.radius;
        let Some((a, b)) = clip(
            w.from,
            w.to,
            [grow(x0, -1.0), grow(y0, -1.0), grow(z0, -1.0)],
            [grow(x1, 1.0), grow(y1, 1.0), grow(z1, 1.0)],
        ) else {
            continue;
        };
        let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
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
                    .draw_series(LineSeries::new(line(ring(k)), WIRE_SURFACE.stroke_width(1)))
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
                            WIRE_SURFACE.stroke_width(1),
                        ))
                        .map_err(err)?;
                }
            }
        }
        chart
            .draw_series(LineSeries::new(line([0.0; 3]), BLACK.stroke_width(2)))
            .map_err(err)?;
    }
    chart
        .draw_series(LineSeries::new(
            m.arm[..=s.upto].iter().map(|p| plot_pt(p[JOINTS])),
            PATH_COLOR.stroke_width(2),
        ))
        .map_err(err)?;
    for &k in &s.shown {
        let color = shade_of(m, k);
        let f = &m.arm[k];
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
    Ok(())
}

/// The part of the segment `a`–`b` inside the box `[lo, hi]` (Liang–Barsky), if any.
fn clip<const N: usize>(
    a: [f64; N],
    b: [f64; N],
    lo: [f64; N],
    hi: [f64; N],
) -> Option<([f64; N], [f64; N])> {
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for i in 0..N {
        let d = b[i] - a[i];
        for (p, q) in [(-d, a[i] - lo[i]), (d, hi[i] - a[i])] {
            if p == 0.0 {
                if q < 0.0 {
                    return None;
                }
            } else {
                let r = q / p;
                if p < 0.0 {
                    t0 = t0.max(r);
                } else {
                    t1 = t1.min(r);
                }
            }
        }
    }
    (t0 <= t1).then(|| {
        let at = |t: f64| std::array::from_fn(|i| a[i] + t * (b[i] - a[i]));
        (at(t0), at(t1))
    })
}

/// The motion projected on the plane of axes `(i, j)` (0 = x, 1 = y, 2 = z), one unit as long
/// on both: the wires as bands of width 2 r_O around their axes, the links as capsules of
/// radius r_L.
fn draw_projection<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    m: &Motion,
    s: &Scene,
    bx: [(f64, f64); 3],
    (i, j): (usize, usize),
    caption: &str,
) -> Result<(), String> {
    let names = ["x (cm)", "y (cm)", "z (cm)"];
    let area = area.titled(caption, ("sans-serif", 16)).map_err(err)?;
    let build = |a: (f64, f64), b: (f64, f64)| {
        ChartBuilder::on(&area)
            .margin(8)
            .x_label_area_size(36)
            .y_label_area_size(52)
            .build_cartesian_2d(a.0..a.1, b.0..b.1)
            .map_err(err)
    };
    // Built once to measure its plotting area (building draws nothing), then with the ranges
    // that make it to scale.
    let px = build(bx[i], bx[j])?.plotting_area().dim_in_pixel();
    let [(a0, a1), (b0, b1)] = equal_aspect(bx[i], bx[j], px);
    let mut chart = build((a0, a1), (b0, b1))?;
    let scale = px.0 as f64 / (a1 - a0);
    chart
        .configure_mesh()
        .x_desc(names[i])
        .y_desc(names[j])
        .x_labels(6)
        .y_labels(6)
        .x_label_formatter(&tick_label(a1 - a0))
        .y_label_formatter(&tick_label(b1 - b0))
        .light_line_style(WHITE)
        .draw()
        .map_err(err)?;
    let (lo, hi) = ([a0, b0], [a1, b1]);
    let flat = |p: [f64; 3]| [p[i], p[j]];
    let width = |r: f64| ((2.0 * r * scale).round() as u32).max(1);
    for w in m.wires {
        if let Some((p, q)) = clip(flat(w.from), flat(w.to), lo, hi) {
            let seg = vec![(p[0], p[1]), (q[0], q[1])];
            chart
                .draw_series(std::iter::once(PathElement::new(
                    seg.clone(),
                    WIRE_BAND.stroke_width(width(w.radius)),
                )))
                .map_err(err)?;
            chart
                .draw_series(std::iter::once(PathElement::new(
                    seg,
                    BLACK.stroke_width(1),
                )))
                .map_err(err)?;
        }
    }
    chart
        .draw_series(LineSeries::new(
            m.arm[..=s.upto].iter().map(|p| {
                let q = flat(p[JOINTS]);
                (q[0], q[1])
            }),
            PATH_COLOR.stroke_width(2),
        ))
        .map_err(err)?;
    let r_px = (m.link_radius * scale).round().max(1.0) as i32;
    for &k in &s.shown {
        let color = shade_of(m, k);
        let body = color.mix(if s.shown.len() > 1 { 0.35 } else { 0.6 });
        let pts: Vec<(f64, f64)> = m.arm[k]
            .iter()
            .map(|&p| {
                let q = flat(p);
                (q[0], q[1])
            })
            .collect();
        // A capsule: the link's band of width 2 r_L and a disc of radius r_L at each end.
        for seg in pts.windows(2) {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    seg.to_vec(),
                    body.stroke_width(width(m.link_radius)),
                )))
                .map_err(err)?;
        }
        chart
            .draw_series(pts.iter().map(|&p| Circle::new(p, r_px, body.filled())))
            .map_err(err)?;
        chart
            .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
            .map_err(err)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests;
