use super::*;

/// The frames of a GIF file and its logical screen size, by walking its blocks.
fn gif_frames(b: &[u8]) -> (usize, (u16, u16)) {
    assert_eq!(&b[..6], b"GIF89a");
    let size = (
        u16::from_le_bytes([b[6], b[7]]),
        u16::from_le_bytes([b[8], b[9]]),
    );
    let table = |flags: u8| {
        if flags & 0x80 != 0 {
            3 << ((flags & 7) + 1)
        } else {
            0
        }
    };
    let mut i = 13 + table(b[10]);
    let sub_blocks = |mut i: usize| {
        while b[i] != 0 {
            i += b[i] as usize + 1;
        }
        i + 1
    };
    let mut frames = 0;
    loop {
        match b[i] {
            0x21 => i = sub_blocks(i + 2),
            0x2c => {
                frames += 1;
                i += 10 + table(b[i + 9]);
                i = sub_blocks(i + 1);
            }
            0x3b => return (frames, size),
            other => panic!("GIF block {other:#x} at byte {i}"),
        }
    }
}

#[test]
fn the_motion_figures_are_written_with_every_frame_of_the_animation() {
    let dir = std::env::temp_dir().join(format!("psac-motion-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // An arm sweeping past a wire, 30 samples and then 100: every sample a frame, then
    // at most GIF_FRAMES.
    for (samples, frames) in [(30, 30), (100, GIF_FRAMES)] {
        let arm: Vec<Pose> = (0..samples)
            .map(|k| {
                let a = k as f64 / (samples - 1) as f64;
                std::array::from_fn(|i| {
                    let r = 15.0 * i as f64;
                    [r * a.cos(), r * a.sin(), 10.0 + 3.0 * i as f64]
                })
            })
            .collect();
        let times: Vec<f64> = (0..samples).map(|k| k as f64 * 0.1).collect();
        let wires = [Wire {
            from: [-1e6, 30.0, 10.0],
            to: [1e6, 30.0, 10.0],
            radius: 3.0,
        }];
        let m = Motion {
            arm: &arm,
            times: &times,
            time_desc: "t (s)",
            wires: &wires,
            link_radius: 5.0,
        };
        motion_figures(&dir, "test motion", &m).unwrap();
        let gif = std::fs::read(dir.join("motion.gif")).unwrap();
        assert_eq!(gif_frames(&gif), (frames + GIF_HOLD, (1100, 520)));
        let svg = std::fs::read_to_string(dir.join("motion.svg")).unwrap();
        for text in [
            "test motion: the arm at 8 instants",
            "top view (x–y)",
            "front view (x–z)",
            "links (r_L = 5 cm)",
        ] {
            assert!(svg.contains(text), "{text}");
        }
        let png = std::fs::read(dir.join("motion.png")).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        assert_eq!(
            (
                u32::from_be_bytes(png[16..20].try_into().unwrap()),
                u32::from_be_bytes(png[20..24].try_into().unwrap())
            ),
            (1500, 820)
        );
    }
    // One sample is a still; none, or instants that do not match, are refused.
    let one = [[[0.0; 3]; JOINTS + 1]];
    let m = |arm: &'static [Pose], times: &'static [f64]| Motion {
        arm,
        times,
        time_desc: "env step",
        wires: &[],
        link_radius: 5.0,
    };
    let leaked: &'static [Pose] = Box::leak(Box::new(one));
    motion_figures(&dir, "still", &m(leaked, &[0.0])).unwrap();
    assert_eq!(
        gif_frames(&std::fs::read(dir.join("motion.gif")).unwrap()).0,
        1 + GIF_HOLD
    );
    assert!(motion_figures(&dir, "none", &m(&[], &[])).is_err());
    assert!(motion_figures(&dir, "mismatch", &m(leaked, &[0.0, 1.0])).is_err());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_projection_is_to_scale() {
    // 100 cm by 50 cm in a 400 × 400 px area: 4 px a cm on both axes, the short axis
    // widened about its middle.
    let [a, b] = equal_aspect((0.0, 100.0), (-25.0, 25.0), (400, 400));
    assert_eq!(a, (0.0, 100.0));
    assert_eq!(b, (-50.0, 50.0));
    // A tall area: the long axis is widened instead.
    let [a, b] = equal_aspect((0.0, 100.0), (0.0, 100.0), (200, 400));
    assert_eq!((a, b), ((0.0, 100.0), (-50.0, 150.0)));
}

#[test]
fn segments_are_clipped_to_the_view() {
    let (lo, hi) = ([0.0, 0.0], [10.0, 10.0]);
    // A wire from far away through the box: only its part inside.
    let (p, q) = clip([-1e6, 5.0], [1e6, 5.0], lo, hi).unwrap();
    let near = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).abs() + (a[1] - b[1]).abs() < 1e-6;
    assert!(near(p, [0.0, 5.0]) && near(q, [10.0, 5.0]), "{p:?} {q:?}");
    // Wholly outside, and parallel to an edge outside it.
    assert!(clip([11.0, 0.0], [20.0, 10.0], lo, hi).is_none());
    assert!(clip([-5.0, -1.0], [5.0, -1.0], lo, hi).is_none());
    // Inside: unchanged. A point (zero length) inside stays.
    assert_eq!(
        clip([1.0, 2.0], [3.0, 4.0], lo, hi),
        Some(([1.0, 2.0], [3.0, 4.0]))
    );
    assert_eq!(
        clip([1.0, 1.0], [1.0, 1.0], lo, hi),
        Some(([1.0, 1.0], [1.0, 1.0]))
    );
    // A diagonal corner cut.
    let (p, q) = clip([-5.0, 5.0], [5.0, 15.0], lo, hi).unwrap();
    assert!(
        (p[0] - 0.0).abs() < 1e-12 && (p[1] - 10.0).abs() < 1e-12,
        "{p:?}"
    );
    assert_eq!(p, q);
}
