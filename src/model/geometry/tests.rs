use super::*;
use nalgebra::{Rotation3, Unit};
use proptest::prelude::*;

fn v(x: f64, y: f64, z: f64) -> V3<f64> {
    V3::new(x, y, z)
}

fn dist(a: [f64; 3], b: [f64; 3], c: [f64; 3], d: [f64; 3]) -> f64 {
    segment_distance(
        v(a[0], a[1], a[2]),
        v(b[0], b[1], b[2]),
        v(c[0], c[1], c[2]),
        v(d[0], d[1], d[2]),
    )
}

/// Dense search over (s, t) with the inner minimum in closed form: an independent check.
fn brute(p1: V3<f64>, q1: V3<f64>, p2: V3<f64>, q2: V3<f64>) -> f64 {
    (0..=4000)
        .map(|k| point_segment_distance(p1 + (q1 - p1) * (k as f64 / 4000.0), p2, q2))
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn parallel_segments() {
    // Parallel, overlapping in projection: the perpendicular distance.
    assert!((dist([0., 0., 0.], [10., 0., 0.], [2., 3., 4.], [12., 3., 4.]) - 5.0).abs() < 1e-14);
    // Anti-parallel, overlapping.
    assert!((dist([0., 0., 0.], [10., 0., 0.], [12., 3., 4.], [2., 3., 4.]) - 5.0).abs() < 1e-14);
    // Parallel, disjoint in projection: end point to end point.
    let want = (5.0f64 * 5.0 + 3.0 * 3.0).sqrt();
    assert!((dist([0., 0., 0.], [10., 0., 0.], [15., 3., 0.], [25., 3., 0.]) - want).abs() < 1e-14);
    // The paper's wire (parallel to x) against a link along x.
    assert!(
        (dist(
            [-50., 0., 10.],
            [50., 0., 10.],
            [-100., 30., 10.],
            [100., 30., 10.]
        ) - 30.0)
            .abs()
            < 1e-14
    );
}

#[test]
fn collinear_segments() {
    // Overlapping on one line: 0.
    assert_eq!(
        dist([0., 0., 0.], [10., 0., 0.], [5., 0., 0.], [15., 0., 0.]),
        0.0
    );
    // Disjoint on one line: the gap.
    assert!((dist([0., 0., 0.], [10., 0., 0.], [13., 0., 0.], [20., 0., 0.]) - 3.0).abs() < 1e-14);
    assert!((dist([0., 0., 0.], [10., 0., 0.], [20., 0., 0.], [13., 0., 0.]) - 3.0).abs() < 1e-14);
}

#[test]
fn zero_length_segments() {
    // Point against segment: the perpendicular foot is inside.
    assert!((dist([5., 4., 0.], [5., 4., 0.], [0., 0., 0.], [10., 0., 0.]) - 4.0).abs() < 1e-14);
    // Point against segment: beyond the end.
    assert!((dist([13., 4., 0.], [13., 4., 0.], [0., 0., 0.], [10., 0., 0.]) - 5.0).abs() < 1e-14);
    // Point against point.
    assert!((dist([1., 2., 3.], [1., 2., 3.], [4., 6., 3.], [4., 6., 3.]) - 5.0).abs() < 1e-14);
    // Segment against point (other order).
    assert!((dist([0., 0., 0.], [10., 0., 0.], [5., 4., 0.], [5., 4., 0.]) - 4.0).abs() < 1e-14);
}

#[test]
fn crossing_and_skew_segments() {
    // Crossing in a plane: 0.
    assert!(dist([-1., 0., 0.], [1., 0., 0.], [0., -1., 0.], [0., 1., 0.]) < 1e-15);
    // Skew, closest points interior: the offset between the planes.
    assert!((dist([-1., 0., 0.], [1., 0., 0.], [0., -1., 2.5], [0., 1., 2.5]) - 2.5).abs() < 1e-14);
    // Skew, closest points at the ends (T shape, not touching).
    let d = dist([0., 0., 0.], [1., 0., 0.], [3., -1., 0.], [3., 1., 0.]);
    assert!((d - 2.0).abs() < 1e-14, "{d}");
}

fn pt() -> impl Strategy<Value = V3<f64>> {
    (-50.0..50.0f64, -50.0..50.0f64, -50.0..50.0f64).prop_map(|(x, y, z)| v(x, y, z))
}

proptest! {
    #[test]
    fn symmetric(p1 in pt(), q1 in pt(), p2 in pt(), q2 in pt()) {
        let d = segment_distance(p1, q1, p2, q2);
        prop_assert!((d - segment_distance(p2, q2, p1, q1)).abs() <= 1e-12 * (1.0 + d));
        prop_assert!((d - segment_distance(q1, p1, q2, p2)).abs() <= 1e-12 * (1.0 + d));
    }

    #[test]
    fn never_above_endpoint_distances(p1 in pt(), q1 in pt(), p2 in pt(), q2 in pt()) {
        let d = segment_distance(p1, q1, p2, q2);
        for (a, b) in [(p1, p2), (p1, q2), (q1, p2), (q1, q2)] {
            prop_assert!(d <= (a - b).norm() + 1e-12);
        }
        prop_assert!(d >= 0.0);
    }

    #[test]
    fn matches_dense_search(p1 in pt(), q1 in pt(), p2 in pt(), q2 in pt()) {
        let d = segment_distance(p1, q1, p2, q2);
        let b = brute(p1, q1, p2, q2);
        // The search samples s on a grid of 1/4000 of a ≤ 174 cm segment.
        prop_assert!(d <= b + 1e-12);
        prop_assert!(b - d < 0.05, "exact {d} vs search {b}");
    }

    #[test]
    fn invariant_under_rigid_motion(p1 in pt(), q1 in pt(), p2 in pt(), q2 in pt(),
                                    axis in pt(), angle in -3.2..3.2f64, shift in pt()) {
        prop_assume!(axis.norm() > 1e-3);
        let r = Rotation3::from_axis_angle(&Unit::new_normalize(axis), angle);
        let m = |p: V3<f64>| r * p + shift;
        let d = segment_distance(p1, q1, p2, q2);
        let e = segment_distance(m(p1), m(q1), m(p2), m(q2));
        prop_assert!((d - e).abs() <= 1e-9 * (1.0 + d), "{d} vs {e}");
    }

    /// Parallel pairs: the distance is the same as for a slightly shifted copy computed via
    /// the dense search (exercises the zero-determinant path).
    #[test]
    fn parallel_pairs_match_search(p1 in pt(), dir in pt(), s in -2.0..2.0f64, off in pt(), len in 0.0..2.0f64) {
        let q1 = p1 + dir;
        let p2 = p1 + off;
        let q2 = p2 + dir * (s * len);
        let d = segment_distance(p1, q1, p2, q2);
        let b = brute(p1, q1, p2, q2);
        prop_assert!(d <= b + 1e-12 && b - d < 0.05, "exact {d} vs search {b}");
    }

    /// The vector's length is the distance, and it is the point of the parallelogram of
    /// differences `Q(t) − P(s)` nearest the origin: no vertex lies below the plane
    /// through it normal to it (`vertex · v ≥ |v|²`).
    #[test]
    fn vector_is_the_shortest_difference(p1 in pt(), q1 in pt(), p2 in pt(), q2 in pt(),
                                         kind in 0..4u8) {
        let (p2, q2) = match kind {
            1 => (p2, p2 + (q1 - p1) * 0.7), // parallel
            2 => (p2, p2),                   // a point
            3 => (p1 + (q1 - p1) * 0.3, q1 + (q1 - p1) * 0.5), // collinear, overlapping
            _ => (p2, q2),
        };
        let u = segment_vector(p1, q1, p2, q2);
        let d = segment_distance(p1, q1, p2, q2);
        prop_assert!((u.norm() - d).abs() <= 1e-9 * (1.0 + d), "|{u:?}| vs {d}");
        for vertex in [p2 - p1, p2 - q1, q2 - p1, q2 - q1] {
            prop_assert!(vertex.dot(&u) >= u.norm_squared() - 1e-7 * (1.0 + d * d),
                "vertex {vertex:?} below the plane of {u:?}");
        }
    }
}

#[test]
fn vectors_on_hard_cases() {
    let x = |a: f64, b: f64, c: f64| v(a, b, c);
    // Parallel, overlapping: every closest pair is 3 up, 4 across.
    let u = segment_vector(x(0., 0., 0.), x(10., 0., 0.), x(2., 3., 4.), x(12., 3., 4.));
    assert!((u - x(0., 3., 4.)).norm() < 1e-12, "{u:?}");
    // Collinear overlapping: zero.
    let u = segment_vector(x(0., 0., 0.), x(10., 0., 0.), x(5., 0., 0.), x(15., 0., 0.));
    assert!(u.norm() < 1e-12);
    // Point against point, and a point beyond a segment's end.
    let u = segment_vector(x(1., 2., 3.), x(1., 2., 3.), x(4., 6., 3.), x(4., 6., 3.));
    assert!((u - x(3., 4., 0.)).norm() < 1e-12);
    let u = segment_vector(
        x(0., 0., 0.),
        x(10., 0., 0.),
        x(13., 4., 0.),
        x(13., 4., 0.),
    );
    assert!((u - x(3., 4., 0.)).norm() < 1e-12);
    // Skew, interior: from the first to the second.
    let u = segment_vector(
        x(-1., 0., 0.),
        x(1., 0., 0.),
        x(0., -1., 2.5),
        x(0., 1., 2.5),
    );
    assert!((u - x(0., 0., 2.5)).norm() < 1e-12);
}

#[test]
fn wire_vectors_pick_the_nearest_wire_and_are_capped() {
    // Link 1 along x from the origin; the other links a point at (10, 0, 0).
    let mut pts = [v(10., 0., 0.); JOINTS + 1];
    pts[0] = v(0., 0., 0.);
    let wire = |y: f64, z: f64| Wire {
        from: [-50.0, y, z],
        to: [50.0, y, z],
        radius: 1.0,
    };
    // Radius 1, link radius 5, safety 2: threshold 8. The nearer axis (20 cm up) is the
    // nearer surface too: margin 12, straight up.
    let near = wire(0.0, 20.0);
    let far = wire(0.0, -30.0);
    let w: [V3<f64>; JOINTS] = link_wire_vectors(&pts, &[far, near], 5.0, 2.0, 200.0);
    assert!((w[0] - v(0., 0., 12.)).norm() < 1e-12, "{:?}", w[0]);
    // A thick wire 24 cm down (radius 10, margin 7) is nearer by margin, though its axis
    // is farther: the vector points to it.
    let thick = Wire {
        radius: 10.0,
        ..wire(0.0, -24.0)
    };
    let w: [V3<f64>; JOINTS] = link_wire_vectors(&pts, &[near, thick], 5.0, 2.0, 200.0);
    assert!((w[0] - v(0., 0., -7.)).norm() < 1e-12, "{:?}", w[0]);
    // Capped at 8 cm: the same direction, 8 long.
    let w: [V3<f64>; JOINTS] = link_wire_vectors(&pts, &[far, near], 5.0, 2.0, 8.0);
    assert!((w[0] - v(0., 0., 8.)).norm() < 1e-12);
    assert!((w[3].norm() - 8.0).abs() < 1e-12);
    // In collision (margin < 0): zero. No wire: zero.
    let w: [V3<f64>; JOINTS] = link_wire_vectors(&pts, &[wire(0.0, 5.0)], 5.0, 2.0, 8.0);
    assert_eq!(w[0].norm(), 0.0);
    let w: [V3<f64>; JOINTS] = link_wire_vectors(&pts, &[], 5.0, 2.0, 8.0);
    assert!(w.iter().all(|u| u.norm() == 0.0));
    // Each vector's length is the link's margin in link_clearance, towards its wire.
    let pts = crate::model::Robot::puma560().joint_points(&[0.3, 1.9, 0.2, 0.1, 0.4, 1.0]);
    let wires = [wire(30.0, 10.0), wire(-20.0, 60.0)];
    let c: Clearance<f64> = link_clearance(&pts, &wires, 5.0, 2.0);
    let w = link_wire_vectors(&pts, &wires, 5.0, 2.0, 1e9);
    for (i, (u, m)) in w.iter().zip(c.margin).enumerate() {
        assert!((u.norm() - m.max(0.0)).abs() < 1e-9, "link {i}");
    }
}

#[test]
fn clearance_of_paper_goal_with_printed_radii() {
    // SPEC §2: at q_g link 4 is 12.36 from the wire, below the printed threshold 18.
    let r = crate::model::Robot::puma560();
    let q_g = [4.4077, 2.1575, 0.4422, 0.0, 0.5419, 1.2661];
    let wire = Wire {
        from: [-100.0, 30.0, 10.0],
        to: [100.0, 30.0, 10.0],
        radius: 3.0,
    };
    let c: Clearance<f64> = link_clearance(&r.joint_points(&q_g), &[wire], 10.0, 5.0);
    assert!((c.distance[3] - 12.36).abs() < 0.01, "{:?}", c.distance);
    assert_eq!(c.f_ob, 0);
    assert_eq!(c.nearest_wire[3], Some(0));
    let c: Clearance<f64> = link_clearance(&r.joint_points(&q_g), &[wire], 5.0, 2.0);
    assert_eq!(c.f_ob, 1);
    assert!((c.min_margin() - (c.distance[3] - 10.0)).abs() < 1e-12);
}

#[test]
fn no_wires_is_free_and_infinitely_far() {
    let r = crate::model::Robot::puma560();
    let c: Clearance<f64> = link_clearance(&r.joint_points(&[0.1f64; 6]), &[], 5.0, 2.0);
    assert_eq!(c.f_ob, 1);
    assert!(c.distance.iter().all(|d| d.is_infinite()));
    assert!(c.min_margin().is_infinite());
}

/// Touching exactly at the threshold is not a collision (eq. 1 is strict).
#[test]
fn threshold_is_strict() {
    let pts = [
        v(0., 0., 0.),
        v(10., 0., 0.),
        v(10., 0., 0.),
        v(10., 0., 0.),
        v(10., 0., 0.),
        v(10., 0., 0.),
        v(10., 0., 0.),
    ];
    let wire = Wire {
        from: [0.0, 10.0, 0.0],
        to: [10.0, 10.0, 0.0],
        radius: 3.0,
    };
    assert_eq!(link_clearance(&pts, &[wire], 5.0, 2.0).f_ob, 1);
    assert_eq!(link_clearance(&pts, &[wire], 5.0, 2.0 + 1e-9).f_ob, 0);
}

/// The smallest margin over links and wires at `q` (the float64 model).
fn min_margin(robot: &crate::model::Robot, q: &[f64; JOINTS], wires: &[Wire]) -> f64 {
    link_clearance(&robot.joint_points(q), wires, 5.0, 2.0).min_margin()
}

#[test]
fn margin_gradient_is_the_derivative_of_the_smallest_margin() {
    // Random poses, each with 1–3 wires through random points near the arm: the analytic
    // gradient against central differences (h = 1e-6 rad) of the float64 smallest margin,
    // to 1e-6 (1 + |g|), except where the smallest two pair margins are within 1e-3 cm
    // (a kink of the min) or the tightest pair's axes meet (u = 0).
    use rand::{Rng, SeedableRng};
    let robot = crate::model::Robot::puma560();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let (mut checked, mut in_collision) = (0, 0);
    for _ in 0..2000 {
        let q: [f64; JOINTS] = std::array::from_fn(|_| rng.random_range(-2.5..2.5));
        let kin = robot.kinematics(&q);
        let wires: Vec<Wire> = (0..rng.random_range(1..=3))
            .map(|_| {
                let link = rng.random_range(1..JOINTS);
                let t = rng.random_range(0.0..1.0);
                let c = kin.points[link] + (kin.points[link + 1] - kin.points[link]) * t;
                let off = V3::new(
                    rng.random_range(-30.0..30.0),
                    rng.random_range(-30.0..30.0),
                    rng.random_range(-30.0..30.0),
                );
                let dir = V3::new(
                    rng.random_range(-1.0..1.0f64),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                ) * 60.0;
                let (a, b) = (c + off - dir, c + off + dir);
                Wire {
                    from: [a.x, a.y, a.z],
                    to: [b.x, b.y, b.z],
                    radius: rng.random_range(1.0..4.0),
                }
            })
            .collect();
        let mut pairs: Vec<(f64, f64)> = (0..JOINTS)
            .flat_map(|i| {
                let pts = kin.points;
                wires.iter().map(move |w| {
                    let (o1, o2) = (crate::model::v3(w.from), crate::model::v3(w.to));
                    let u = segment_vector(pts[i], pts[i + 1], o1, o2);
                    (u.norm() - (5.0 + w.radius + 2.0), u.norm())
                })
            })
            .collect();
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        if pairs.len() > 1 && pairs[1].0 - pairs[0].0 < 1e-3 || pairs[0].1 < 1e-3 {
            continue;
        }
        let g = margin_gradient(&kin, &wires, 5.0, 2.0);
        let norm = g.iter().map(|x| x * x).sum::<f64>().sqrt();
        for j in 0..JOINTS {
            let h = 1e-6;
            let (mut lo, mut hi) = (q, q);
            lo[j] -= h;
            hi[j] += h;
            let fd =
                (min_margin(&robot, &hi, &wires) - min_margin(&robot, &lo, &wires)) / (2.0 * h);
            assert!(
                (g[j] - fd).abs() <= 1e-6 * (1.0 + norm),
                "q {q:?} joint {j}: {} vs {fd}",
                g[j]
            );
        }
        checked += 1;
        in_collision += usize::from(pairs[0].0 < 0.0);
    }
    assert!(
        checked > 1000 && in_collision > 100 && checked - in_collision > 300,
        "{checked} checked, {in_collision} in collision"
    );
}

#[test]
fn margin_gradient_hard_cases() {
    let robot = crate::model::Robot::puma560();
    let q = [0.3, -0.7, 0.4, 0.2, -0.5, 0.1];
    let kin = robot.kinematics(&q);
    // No wire: zero.
    assert_eq!(margin_gradient(&kin, &[], 5.0, 2.0), [0.0; JOINTS]);
    // A wire from link 3's end point p_3 (u = 0 exactly): zero, not NaN.
    let (a, b) = (kin.points[3], kin.points[4]);
    let across = (b - a).cross(&V3::new(0.0, 0.0, 1.0)).normalize() * 50.0;
    let wire = Wire {
        from: [a.x, a.y, a.z],
        to: [(a + across).x, (a + across).y, (a + across).z],
        radius: 1.0,
    };
    let g = margin_gradient(&kin, &[wire], 5.0, 2.0);
    assert!(g.iter().all(|x| *x == 0.0), "{g:?}");
    // A wire tightest on link 1 (p_1 → p_2): joints after it do not move it.
    let (a, b) = (kin.points[1], kin.points[2]);
    let mid = (a + b) * 0.5 + V3::new(0.0, 0.0, 12.0);
    let along = (b - a).cross(&V3::new(0.0, 0.0, 1.0)).normalize() * 5.0;
    let wire = Wire {
        from: [(mid - along).x, (mid - along).y, (mid - along).z],
        to: [(mid + along).x, (mid + along).y, (mid + along).z],
        radius: 1.0,
    };
    let g = margin_gradient(&kin, &[wire], 5.0, 2.0);
    assert!(
        g[2..].iter().all(|x| *x == 0.0) && g[..2].iter().any(|x| *x != 0.0),
        "{g:?}"
    );
    // segment_closest: its point lies on the first segment, the vector ends on the second,
    // and its length is segment_distance (parallel and zero-length pairs included).
    let cases = [
        (v(0., 0., 0.), v(10., 0., 0.), v(2., 3., 4.), v(12., 3., 4.)),
        (v(1., 1., 1.), v(1., 1., 1.), v(0., 5., 0.), v(9., 5., 0.)),
        (v(0., 0., 0.), v(4., 4., 0.), v(4., 0., 1.), v(0., 4., 1.)),
    ];
    for (p1, q1, p2, q2) in cases {
        let (a, u) = segment_closest(p1, q1, p2, q2);
        assert!(point_segment_distance(a, p1, q1) < 1e-12);
        assert!(point_segment_distance(a + u, p2, q2) < 1e-12);
        assert!((u.norm() - segment_distance(p1, q1, p2, q2)).abs() < 1e-12);
        assert_eq!(u, segment_vector(p1, q1, p2, q2));
    }
}

#[test]
fn the_shield_projects_a_step_onto_the_predicted_margin() {
    let g = [30.0, -12.0, 5.0, 0.0, 0.0, 0.0];
    let gg: f64 = g.iter().map(|x| x * x).sum();
    let dot = |a: &[f64; JOINTS], b: &[f64; JOINTS]| (0..JOINTS).map(|j| a[j] * b[j]).sum::<f64>();
    // Predicted margin above s, no wire, or a zero gradient: the step as it was.
    let dq = [0.01, 0.02, -0.01, 0.03, 0.0, -0.02];
    assert_eq!(shield(5.0, &g, dq, 1.0, 0.05), dq);
    assert_eq!(shield(f64::INFINITY, &[0.0; JOINTS], dq, 1.0, 0.05), dq);
    assert_eq!(shield(0.2, &[0.0; JOINTS], dq, 1.0, 0.05), dq);
    // Closing on the wire: moved along g until the prediction is s, no more.
    let dq = [-0.03, 0.02, 0.0, 0.01, 0.0, 0.0];
    let m = 1.5;
    assert!(m + dot(&g, &dq) < 1.0);
    let out = shield(m, &g, dq, 1.0, 0.05);
    assert!((m + dot(&g, &out) - 1.0).abs() < 1e-12);
    let k = (out[0] - dq[0]) / g[0];
    for j in 0..JOINTS {
        assert!((out[j] - dq[j] - k * g[j]).abs() < 1e-15, "along g");
    }
    assert!(k > 0.0 && (k - (1.0 - m - dot(&g, &dq)) / gg).abs() < 1e-15);
    // Already inside s (a start near a wire): the step opens the margin to s.
    let out = shield(0.1, &g, [0.0; JOINTS], 1.0, 0.05);
    assert!((0.1 + dot(&g, &out) - 1.0).abs() < 1e-12);
    // A correction beyond the action space is clipped to it.
    let out = shield(
        0.0,
        &[0.5, 0.0, 0.0, 0.0, 0.0, 0.0],
        [0.0; JOINTS],
        1.0,
        0.05,
    );
    assert_eq!(out, [0.05, 0.0, 0.0, 0.0, 0.0, 0.0]);
}
