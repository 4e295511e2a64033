//! The motion figure's key, and the geometry of drawing a wire's band.

use super::*;

/// Beside the views: what the lines are, and the colour bar of the shown instants.
pub(super) fn draw_key<DB: DrawingBackend>(
    side: &DrawingArea<DB, Shift>,
    m: &Motion,
    s: &Scene,
) -> Result<(), String> {
    let look = Preset::Screen.look();
    let (legend_area, bar_area) = side.split_vertically(150);
    legend(
        &legend_area,
        &[
            ("end-effector path".into(), PATH_COLOR.to_rgba()),
            ("wire axis".into(), BLACK.to_rgba()),
            ("wire surface (r_O)".into(), WIRE_SURFACE.to_rgba()),
            (
                format!("links (r_L = {} cm)", m.link_radius),
                shade_color(0.5).mix(0.5),
            ),
        ],
        &look,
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
    let n = (m.arm.len() - 1).max(1) as f64;
    let label = tick_label(m.times[m.arm.len() - 1] - m.times[0]);
    for &k in &s.shown {
        let y = top + (k as f64 / n * (height - 1) as f64) as i32;
        bar_area
            .draw(&PathElement::new(vec![(34, y), (40, y)], BLACK))
            .map_err(err)?;
        bar_area
            .draw(&Text::new(label(&m.times[k]), (44, y - 7), font.clone()))
            .map_err(err)?;
    }
    Ok(())
}

/// Two unit vectors perpendicular to `d` and to each other (any such pair when `d` is zero).
pub(super) fn perpendicular(d: [f64; 3]) -> ([f64; 3], [f64; 3]) {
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
