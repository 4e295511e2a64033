//! Figures, each written twice: a PNG and an SVG beside it (same name, `.svg`). Joint-angle
//! curves (the paper's Fig. 9), the arm's motion around the wires (Fig. 8: a 3-D view and two
//! orthogonal projections, all to scale, and an animated GIF of the episode), and panels of
//! curves with confidence bands. Legends sit outside the data. Text is drawn with DejaVu Sans,
//! built into the binary (`assets/fonts/`, its licence beside it), or the TrueType file
//! `PSAC_FONT` names. Panels and joint curves come at two sizes ([`Preset`]): for a screen,
//! and for a paper (3.5 in panels at 300 dpi, no text under 8 pt).

mod joints;
mod motion;
mod panels;

pub use joints::{joints_png, joints_png_over};
pub use motion::{motion_figures, to_scale, Motion};
pub use panels::{panels_png, Panel, Series};

use plotters::coord::Shift;
use plotters::prelude::*;
use std::sync::OnceLock;

/// DejaVu Sans (Bitstream Vera licence: `assets/fonts/DejaVuSans-LICENSE.txt`): the plots need
/// no system font.
static BUILT_IN_FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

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

/// Which sizes the panels and joint curves are drawn at.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Preset {
    /// For a screen: 880 × 420 px panels, 14 px text, up to the caller's columns.
    #[default]
    Screen,
    /// For a paper printed at 300 dpi: 3.5 × 2.5 in panels (a column of a two-column page),
    /// text of 8.3 pt and more, at most 2 panels a row (7 in, the page's width).
    Paper,
}

/// The sizes of a figure's parts in pixels, from a [`Preset`]. Text sizes are plotters' font
/// sizes, 1.24 times the em (the SVG's `font-size`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Look {
    /// One panel (legend included).
    pub panel: (u32, u32),
    /// The figure's title.
    pub title: u32,
    /// A panel's caption.
    pub caption: u32,
    /// Axis names, tick labels and legend entries: the smallest text.
    pub text: u32,
    /// A curve's width.
    pub line: u32,
    /// A dot's radius.
    pub dot: u32,
    /// The most panels in a row.
    pub max_cols: usize,
    /// The fine grid between the ticks (off in print).
    pub fine_grid: bool,
}

impl Preset {
    /// Its sizes.
    pub fn look(self) -> Look {
        match self {
            Preset::Screen => Look {
                panel: (880, 420),
                title: 26,
                caption: 20,
                text: 14,
                line: 2,
                dot: 4,
                max_cols: usize::MAX,
                fine_grid: true,
            },
            // 300 px an inch: 8 pt is an em of 33.3 px, a plotters size of 41.3.
            Preset::Paper => Look {
                panel: (1050, 750),
                title: 58,
                caption: 50,
                text: 43,
                line: 5,
                dot: 9,
                max_cols: 2,
                fine_grid: false,
            },
        }
    }
}

impl Look {
    /// The size in points of text of plotters' size `size` when the figure is printed with
    /// its panels 3.5 in wide.
    pub fn points_at_paper_width(&self, size: u32) -> f64 {
        size as f64 / 1.24 * 3.5 * 72.0 / self.panel.0 as f64
    }

    /// DejaVu Sans's mean character width at the smallest text with some room (half of
    /// plotters' size, 0.62 em).
    fn char_w(&self) -> f64 {
        0.5 * self.text as f64
    }

    /// The width a legend of `labels` takes: the swatch and the longest label, at most 40% of
    /// a panel.
    fn legend_width(&self, labels: &[String]) -> u32 {
        let chars = labels.iter().map(|l| l.chars().count()).max().unwrap_or(0);
        let want = 2.6 * self.text as f64 + chars as f64 * self.char_w() + 8.0;
        (want as u32).clamp(4 * self.text, self.panel.0 * 2 / 5)
    }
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

/// Draws a figure twice: as a PNG at `path` and as an SVG beside it, each rendered at a fresh
/// temporary name and renamed into place ([`crate::files::render_to`]).
macro_rules! png_and_svg {
    ($path:expr, $size:expr, $draw:ident ( $($arg:expr),* )) => {{
        let path: &std::path::Path = $path;
        crate::files::render_to(path, |tmp| {
            let png = BitMapBackend::new(tmp, $size).into_drawing_area();
            $draw(&png, $($arg),*)?;
            png.present().map_err(err)
        })?;
        crate::files::render_to(&path.with_extension("svg"), |tmp| {
            let svg = SVGBackend::new(tmp, $size).into_drawing_area();
            $draw(&svg, $($arg),*)?;
            svg.present().map_err(err)
        })
    }};
}
use png_and_svg;

/// A legend in its own area: a line in each entry's colour and its label, one per row; what
/// does not fit is summed up in a last row.
fn legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[(String, RGBAColor)],
    look: &Look,
) -> Result<(), String> {
    let (w, h) = area.dim_in_pixel();
    let text = look.text as i32;
    let swatch = (1.8 * text as f64) as i32;
    // Labels too long for the area end in "…".
    let chars = ((w as f64 - swatch as f64 - 12.0) / look.char_w()).max(4.0) as usize;
    let cut = |l: &str| {
        if l.chars().count() > chars {
            l.chars().take(chars - 1).collect::<String>() + "…"
        } else {
            l.to_string()
        }
    };
    let row = (1.3 * text as f64) as i32;
    let top = 3 * text;
    let fit = ((h as i32 - top) / row).max(1) as usize;
    let shown = if entries.len() > fit {
        fit - 1
    } else {
        entries.len()
    };
    let font = ("sans-serif", text).into_font();
    for (i, (label, color)) in entries.iter().take(shown).enumerate() {
        let y = top + i as i32 * row;
        area.draw(&PathElement::new(
            vec![(4, y), (4 + swatch - 4, y)],
            color.stroke_width(look.line + 1),
        ))
        .map_err(err)?;
        area.draw(&Text::new(
            cut(label),
            (swatch + 6, y - text / 2),
            font.clone(),
        ))
        .map_err(err)?;
    }
    if shown < entries.len() {
        area.draw(&Text::new(
            format!("... and {} more", entries.len() - shown),
            (swatch + 6, top + shown as i32 * row - text / 2),
            font,
        ))
        .map_err(err)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests;
