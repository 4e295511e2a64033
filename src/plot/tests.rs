//! Tick labels and ranges of the figures.

use super::*;

#[test]
fn ticks_get_the_decimals_their_spacing_needs() {
    let f = tick_label(4.6); // ticks 0.5 apart
    assert_eq!(f(&3.5), "3.5");
    assert_eq!(f(&-1e-17), "0.0");
    let g = tick_label(3360.0); // env steps
    assert_eq!(g(&3500.0), "3500");
    let h = tick_label(1.06); // a rate
    assert_eq!(h(&0.3), "0.3");
}

#[test]
fn one_value_gets_a_round_range() {
    // A one-epoch run: every x is 2048.
    let (lo, hi) = range([2048.0, 2048.0].into_iter());
    assert!(
        (lo - 1945.6).abs() < 1e-9 && (hi - 2150.4).abs() < 1e-9,
        "{lo} {hi}"
    );
    let (lo, hi) = range(std::iter::once(0.0));
    assert_eq!((lo, hi), (-0.5, 0.5));
}

#[test]
fn the_motion_figure_is_to_scale() {
    // A path 50 cm wide and 200 cm tall: every axis gets the 200 cm span, around its own
    // middle, so a centimetre is as long on each.
    let r = to_scale([(0.0, 50.0), (-10.0, 10.0), (-100.0, 100.0)]);
    assert_eq!(r, [(-75.0, 125.0), (-100.0, 100.0), (-100.0, 100.0)]);
    for (got, want) in r.iter().zip([(0.0, 50.0), (-10.0, 10.0), (-100.0, 100.0)]) {
        assert!(got.0 <= want.0 && got.1 >= want.1, "{got:?} holds {want:?}");
    }
}

/// Every `font-size` an SVG's text is drawn at.
fn font_sizes(svg: &str) -> Vec<f64> {
    svg.split("font-size=\"")
        .skip(1)
        .filter_map(|s| s.split('"').next()?.parse().ok())
        .collect()
}

/// The width and height a PNG file declares.
fn png_size(path: &std::path::Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap();
    assert_eq!(&b[1..4], b"PNG");
    let at = |i: usize| u32::from_be_bytes(b[i..i + 4].try_into().unwrap());
    (at(16), at(20))
}

#[test]
fn the_paper_preset_has_3_5_inch_panels_no_text_under_8_pt_and_no_empty_cell() {
    let dir = std::env::temp_dir().join(format!("psac-panels-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let panel = |i: usize| Panel {
        title: format!("panel {i}"),
        x_desc: "env steps".into(),
        y_desc: "fraction of episodes".into(),
        series: vec![Series {
            label: "P-SAC".into(),
            points: (0..20)
                .map(|k| (k as f64 * 3200.0, (k as f64 / 20.0)))
                .collect(),
            band: (0..20)
                .map(|k| (k as f64 * 3200.0, k as f64 / 25.0, k as f64 / 18.0))
                .collect(),
            dots: Vec::new(),
        }],
        y_clip: Some((0.0, 1.0)),
    };
    let panels: Vec<Panel> = (0..5).map(panel).collect();
    let path = dir.join("p.png");
    // The screen: 3 columns asked, 3 given (2 rows).
    panels_png(&path, "five panels", &panels, 3, Preset::Screen).unwrap();
    let screen = Preset::Screen.look();
    assert_eq!(
        png_size(&path),
        (3 * screen.panel.0, 2 * screen.panel.1 + 2 * screen.title)
    );
    // The paper: at most 2 columns (7 in), 3.5 in each at 300 dpi; 3 rows, the last of one
    // panel as wide as the row.
    panels_png(&path, "five panels", &panels, 3, Preset::Paper).unwrap();
    let paper = Preset::Paper.look();
    assert_eq!(paper.panel.0, 1050, "3.5 in at 300 dpi");
    assert_eq!(
        png_size(&path),
        (2 * 1050, 3 * paper.panel.1 + 2 * paper.title)
    );
    let svg = std::fs::read_to_string(path.with_extension("svg")).unwrap();
    let sizes = font_sizes(&svg);
    assert!(
        sizes.len() > 20,
        "tick labels, captions and legends: {sizes:?}"
    );
    // The SVG's font-size is the em in pixels; at 300 dpi a point is 300/72 px.
    let smallest = sizes.iter().cloned().fold(f64::INFINITY, f64::min);
    assert!(
        smallest * 72.0 / 300.0 >= 8.0,
        "smallest text {smallest} px = {} pt",
        smallest * 72.0 / 300.0
    );
    assert!((paper.points_at_paper_width(paper.text) - smallest * 72.0 / 300.0).abs() < 0.01);
    // Every panel is drawn: five captions, none "no data".
    for i in 0..5 {
        let caption = format!("panel {i}");
        assert!(svg.lines().any(|l| l.trim() == caption), "{caption}");
    }
    // On the screen preset the same text is about 3 pt at paper width: what the preset is for.
    assert!(screen.points_at_paper_width(screen.text) < 5.0);
    let _ = std::fs::remove_dir_all(&dir);
}
