use super::*;
use crate::model::{DhRow, V3};
use proptest::prelude::*;

fn puma() -> Robot {
    Robot::puma560()
}

fn checker<'a>(robot: &'a Robot, wires: &'a [Wire]) -> PathChecker<'a> {
    PathChecker::new(
        robot,
        wires,
        5.0,
        1.0,
        [-std::f64::consts::TAU; JOINTS],
        [std::f64::consts::TAU; JOINTS],
        CertifyLimits::default(),
    )
}

fn lerp(a: &[f64; JOINTS], b: &[f64; JOINTS], t: f64) -> [f64; JOINTS] {
    std::array::from_fn(|j| a[j] + t * (b[j] - a[j]))
}

/// The smallest margin over `samples + 1` evenly spaced configurations of each segment.
fn dense_min(robot: &Robot, wires: &[Wire], path: &[[f64; JOINTS]], samples: usize) -> f64 {
    let mut m = f64::INFINITY;
    for w in path.windows(2) {
        for k in 0..=samples {
            let q = lerp(&w[0], &w[1], k as f64 / samples as f64);
            let c = link_clearance::<f64>(&robot.joint_points(&q), wires, 5.0, 1.0);
            m = m.min(c.min_margin());
        }
    }
    m
}

fn margin(robot: &Robot, wires: &[Wire], q: &[f64; JOINTS]) -> f64 {
    link_clearance::<f64>(&robot.joint_points(q), wires, 5.0, 1.0).min_margin()
}

const QS: [f64; JOINTS] = [2.8369, 2.1575, 0.4422, 0.0, 0.5419, -0.3047];

/// A short wire (±4 cm) through the middle of link 4 (`p_3 → p_4`) at configuration `q`,
/// along the direction joint 1 moves that point, moved `offset` cm off the link along the
/// common normal of both (pointing away from joint 1's axis). Turning joint 1 sweeps the
/// link along the wire: at `q` the link is exactly `offset` from the wire's axis, and
/// farther at every other angle (the arc curves away from the outward normal).
fn wire_across_link4(q: &[f64; JOINTS], offset: f64) -> Wire {
    let p = puma().joint_points(q);
    let m = (p[3] + p[4]) * 0.5;
    let u = (p[4] - p[3]).normalize();
    let t = V3::new(-m.y, m.x, 0.0).normalize();
    let mut n = u.cross(&t).normalize();
    if n.dot(&V3::new(m.x, m.y, 0.0)) < 0.0 {
        n = -n;
    }
    let c = m + n * offset;
    let (a, b) = (c - t * 4.0, c + t * 4.0);
    Wire {
        from: [a.x, a.y, a.z],
        to: [b.x, b.y, b.z],
        radius: 0.5,
    }
}

#[test]
fn a_link_passing_through_a_wire_between_two_clear_samples_is_caught() {
    let robot = puma();
    let qa = QS;
    let mut qb = QS;
    qb[0] += 0.8;
    let mid = lerp(&qa, &qb, 0.5);
    let wires = [wire_across_link4(&mid, 0.0)];
    // Both samples are clear, by centimetres; the middle of the motion is not.
    assert!(margin(&robot, &wires, &qa) > 2.0);
    assert!(margin(&robot, &wires, &qb) > 2.0);
    assert!(margin(&robot, &wires, &mid) < -5.0);
    let c = checker(&robot, &wires).check(&[qa, qb]);
    assert!(!c.certified);
    match c.violation {
        Some(Violation::Collision { at, margin }) => {
            assert_eq!(at.segment, 0);
            assert!(at.tau > 0.0 && at.tau < 1.0, "{at:?}");
            assert!(margin <= 0.0);
        }
        v => panic!("expected a collision, got {v:?}"),
    }
}

#[test]
fn near_misses_between_samples_are_told_apart_from_touches() {
    // The wire moved sideways so that the link passes it with a margin of about ±0.05 cm
    // between two samples whose margins are centimetres: the sign decides.
    let robot = puma();
    let qa = QS;
    let mut qb = QS;
    qb[0] += 0.8;
    let mid = lerp(&qa, &qb, 0.5);
    let threshold = 5.0 + 0.5 + 1.0;
    for (delta, clear) in [(0.05, true), (-0.05, false), (0.5, true), (-0.01, false)] {
        let wires = [wire_across_link4(&mid, threshold + delta)];
        let truth = dense_min(&robot, &wires, &[qa, qb], 20_000);
        assert_eq!(truth > 0.0, clear, "delta {delta}: dense min {truth}");
        assert!(margin(&robot, &wires, &qa) > 1.0 && margin(&robot, &wires, &qb) > 1.0);
        let c = checker(&robot, &wires).check(&[qa, qb]);
        assert_eq!(c.certified, clear, "delta {delta}: {c:?}");
        if clear {
            assert!(
                c.lower_bound > 0.0 && c.lower_bound <= truth + 1e-9,
                "{c:?}"
            );
            // The smallest clearance found is the true one to within the last split.
            assert!(c.min_clearance >= truth - 1e-9 && c.min_clearance < truth + 0.05);
        }
    }
}

#[test]
fn clear_paths_agree_with_a_hundredfold_denser_sampling() {
    use rand::{Rng, SeedableRng};
    let robot = puma();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let (mut certified, mut refused) = (0, 0);
    for _ in 0..120 {
        let qa: [f64; JOINTS] = std::array::from_fn(|j| QS[j] + rng.random_range(-0.5..0.5));
        let qb: [f64; JOINTS] = std::array::from_fn(|j| qa[j] + rng.random_range(-1.0..1.0));
        let path: Vec<[f64; JOINTS]> = (0..=10)
            .map(|k| {
                let q = lerp(&qa, &qb, k as f64 / 10.0);
                std::array::from_fn(|j| q[j] + rng.random_range(-0.03..0.03))
            })
            .collect();
        let wires: Vec<Wire> = (0..rng.random_range(1..4))
            .map(|_| {
                let c: [f64; 3] = std::array::from_fn(|_| rng.random_range(-70.0..70.0));
                let d: [f64; 3] = std::array::from_fn(|_| rng.random_range(-60.0..60.0));
                Wire {
                    from: [c[0] - d[0], c[1] - d[1], c[2] - d[2]],
                    to: [c[0] + d[0], c[1] + d[1], c[2] + d[2]],
                    radius: 1.0,
                }
            })
            .collect();
        let c = checker(&robot, &wires).check(&path);
        let dense = dense_min(&robot, &wires, &path, 100);
        if c.certified {
            certified += 1;
            assert!(dense > 0.0, "certified, yet dense sampling finds {dense}");
            assert!(c.lower_bound <= dense + 1e-9, "{} > {dense}", c.lower_bound);
            assert!(c.min_clearance >= dense - 1e-9 || c.min_clearance <= dense);
        } else {
            refused += 1;
            if dense <= 0.0 {
                assert!(matches!(c.violation, Some(Violation::Collision { .. })));
            }
        }
        if dense <= 0.0 {
            assert!(!c.certified, "dense sampling finds {dense}, yet certified");
        }
    }
    // Both verdicts occur: the test is not vacuous.
    assert!(
        certified >= 10 && refused >= 10,
        "{certified} certified, {refused} not"
    );
}

#[test]
fn joint_limits_and_non_finite_waypoints_are_violations() {
    let robot = puma();
    let c = checker(&robot, &[]);
    assert!(c.check(&[QS, QS]).certified, "no wires: clear");
    let mut out = QS;
    out[2] = 7.0;
    assert_eq!(
        c.check(&[QS, out]).violation,
        Some(Violation::OutOfRange {
            waypoint: 1,
            joint: 3
        })
    );
    let mut nan = QS;
    nan[0] = f64::NAN;
    assert_eq!(
        c.check(&[nan]).violation,
        Some(Violation::NotFinite { waypoint: 0 })
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]
    /// On random arms, no point of any link travels farther along a linear joint motion
    /// than the bound says (path length over 400 steps of the motion, at 5 points of
    /// each link).
    #[test]
    fn the_travel_bound_holds_on_random_arms(
        rows in prop::collection::vec((-3.2..3.2f64, -60.0..60.0f64, -60.0..60.0f64, -3.2..3.2f64), 6),
        q in prop::collection::vec(-6.0..6.0f64, 6),
        dq in prop::collection::vec(-1.0..1.0f64, 6),
    ) {
        let dh: [DhRow; JOINTS] = std::array::from_fn(|i| DhRow {
            alpha: rows[i].0, d: rows[i].1, a: rows[i].2, offset: rows[i].3,
        });
        let robot = Robot { dh };
        let q0: [f64; JOINTS] = std::array::from_fn(|j| q[j]);
        let dq: [f64; JOINTS] = std::array::from_fn(|j| dq[j]);
        let bound = LeverArms::of(&robot).travel(&dq);
        let steps = 400;
        let pts: Vec<[V3<f64>; JOINTS + 1]> = (0..=steps)
            .map(|k| {
                let t = k as f64 / steps as f64;
                robot.joint_points(&std::array::from_fn(|j| q0[j] + t * dq[j]))
            })
            .collect();
        for i in 0..JOINTS {
            for lambda in [0.0, 0.25, 0.5, 0.75, 1.0] {
                let at = |p: &[V3<f64>; JOINTS + 1]| p[i] * (1.0 - lambda) + p[i + 1] * lambda;
                let travelled: f64 = pts.windows(2).map(|w| (at(&w[1]) - at(&w[0])).norm()).sum();
                prop_assert!(travelled <= bound[i] * (1.0 + 1e-9) + 1e-9,
                    "link {} at {lambda}: travelled {travelled} > bound {}", i + 1, bound[i]);
            }
        }
    }
}
