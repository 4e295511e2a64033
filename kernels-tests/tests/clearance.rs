//! `clearance` kernel vs the float64 model (src/model/geometry.rs, `link_clearance`).
//! The reference gets the very f32 points and wires the kernel gets (as f64), so the comparison
//! measures the kernel alone. Tolerances: distances 1e-3 cm absolute or 1e-5 relative;
//! `f_ob` identical except where the margin is within 1e-3 cm of the threshold.

use kernels_tests::{assert_no_mismatch, close, ctx, random_configs, rng, SIZES};
use psac::kernels::{ClearanceKernel, FkKernel, GpuWire};
use psac::model::{link_clearance, point_segment_distance, Clearance, Robot, Wire, V3};
use rand::Rng;
use rayon::prelude::*;

type Points = [[f32; 3]; 7];

fn check(points: &[Points], wires: &[Wire]) -> (usize, usize) {
    let gpu_wires: Vec<GpuWire> = wires.iter().map(|w| GpuWire::new(w, 0.0, 0.0)).collect();
    // The kernel sees thresholds as f32: give the reference the same rounded wires.
    let ref_wires: Vec<Wire> = gpu_wires
        .iter()
        .map(|w| Wire {
            from: w.p.map(f64::from),
            to: w.q.map(f64::from),
            radius: w.threshold as f64,
        })
        .collect();
    let out = ClearanceKernel::new(ctx()).run(ctx(), points, &gpu_wires);
    assert_eq!(out.len(), points.len());
    let results: Vec<Result<u32, String>> = points
        .par_iter()
        .zip(&out)
        .enumerate()
        .map(|(i, (p, got))| {
            let pts: [V3<f64>; 7] =
                std::array::from_fn(|k| V3::new(p[k][0] as f64, p[k][1] as f64, p[k][2] as f64));
            let want: Clearance<f64> = link_clearance(&pts, &ref_wires, 0.0, 0.0);
            for l in 0..6 {
                let (g, w) = (got.distances()[l], want.distance[l]);
                let ok = if w.is_infinite() {
                    g.is_infinite()
                } else {
                    close(g, w, 1e-3, 1e-5)
                };
                if !ok {
                    return Err(format!("item {i} link {}: distance {g} vs {w}", l + 1));
                }
            }
            let (g, w) = (got.margin(), want.min_margin());
            if !(if w.is_infinite() {
                g.is_infinite()
            } else {
                close(g, w, 1e-3, 1e-5)
            }) {
                return Err(format!("item {i}: margin {g} vs {w}"));
            }
            if got.f_ob != want.f_ob && w.abs() > 1e-3 {
                return Err(format!(
                    "item {i}: f_ob {} vs {} at margin {w}",
                    got.f_ob, want.f_ob
                ));
            }
            if got.f_ob > 1 {
                return Err(format!("item {i}: f_ob unwritten ({:#x})", got.f_ob));
            }
            Ok(want.f_ob)
        })
        .collect();
    let bad: Vec<&String> = results.iter().filter_map(|r| r.as_ref().err()).collect();
    assert_no_mismatch(&bad);
    let free = results.iter().filter(|r| matches!(r, Ok(1))).count();
    (free, results.len() - free)
}

fn wire(p: [f64; 3], q: [f64; 3], threshold: f64) -> Wire {
    Wire {
        from: p,
        to: q,
        radius: threshold,
    }
}

fn chain(p: [[f32; 3]; 7]) -> Points {
    p
}

#[test]
fn clearance_should_match_reference_on_hard_cases() {
    let x = [10.0f32, 0.0, 0.0];
    let o = [0.0f32; 3];
    let cases = vec![
        // Link 1 parallel to the wire at distance 10, other links zero-length at its end.
        chain([o, x, x, x, x, x, x]),
        // Collinear with the wire, overlapping and disjoint.
        chain([
            [-5.0, 30.0, 10.0],
            [5.0, 30.0, 10.0],
            [150.0, 30.0, 10.0],
            [150.0, 30.0, 10.0],
            [160.0, 30.0, 10.0],
            [160.0, 30.0, 10.0],
            [170.0, 30.0, 10.0],
        ]),
        // Every link zero-length (a single point).
        chain([[1.0, 2.0, 3.0]; 7]),
        // Crossing the wire exactly.
        chain([
            [0.0, 20.0, 10.0],
            [0.0, 40.0, 10.0],
            [0.0, 40.0, 30.0],
            [5.0, 40.0, 30.0],
            [5.0, 40.0, 30.0],
            [5.0, 40.0, 30.0],
            [5.0, 40.0, 30.0],
        ]),
        // Skew, interior closest points.
        chain([
            [0.0, 0.0, 0.0],
            [0.0, 60.0, 20.0],
            [30.0, 60.0, 20.0],
            [30.0, 0.0, -20.0],
            [30.0, 0.0, -20.0],
            [-30.0, 10.0, 0.0],
            [-30.0, 10.0, 0.0],
        ]),
    ];
    let wires = [
        wire([-100.0, 30.0, 10.0], [100.0, 30.0, 10.0], 10.0),
        wire([10.0, 10.0, 0.0], [20.0, 10.0, 0.0], 10.0), // parallel to link 1 of case 0
        wire([3.0, 3.0, 3.0], [3.0, 3.0, 3.0], 1.0),      // a zero-length wire (a sphere)
    ];
    check(&cases, &wires);
    check(&cases, &wires[..1]);
    // No wires at all: infinitely far, collision-free.
    check(&cases, &[]);
}

#[test]
fn clearance_should_match_reference_at_every_size() {
    let mut rng = rng(3);
    let robot = Robot::puma560();
    // Random wires, but none within reach of the base: p_0 = p_1 = the origin for every
    // configuration, so such a wire would make every configuration collide.
    let wires: Vec<Wire> = (0..3)
        .map(|_| loop {
            let mut p = || std::array::from_fn(|_| rng.random_range(-60.0..60.0));
            let (a, b) = (p(), p());
            let w = wire(a, b, rng.random_range(5.0..15.0));
            let to_base = point_segment_distance(V3::zeros(), V3::from(a), V3::from(b));
            if to_base > w.radius + 15.0 {
                break w;
            }
        })
        .chain([wire([-100.0, 30.0, 10.0], [100.0, 30.0, 10.0], 10.0)])
        .collect();
    for n in SIZES {
        let q = random_configs(&mut rng, n);
        let points = FkKernel::new(ctx()).run(ctx(), &robot, &q);
        let (free, hit) = check(&points, &wires);
        if n >= 1000 {
            assert!(
                free > 0 && hit > 0,
                "n = {n}: {free} free, {hit} colliding: both must occur"
            );
        }
    }
}
