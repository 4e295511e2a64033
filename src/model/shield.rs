//! The safety shield over every link–wire pair and along the step (`env.shield = "all"`,
//! beyond the paper). [`super::shield()`] (`"tightest"`) projects a step onto one half-space:
//! the tightest pair's first-order margin at the step's end. Two things slip past it: a second
//! pair that the step closes while the tightest one opens, and curvature (the first-order
//! prediction says clear, the true margin at the end does not). [`shield_all`]:
//!
//! 1. takes every pair's margin `m_p` and gradient `g_p` at the current configuration `q_l`
//!    (the envelope gradient of [`super::margin_gradient`], pair by pair);
//! 2. projects the step onto each violated half-space `m_p + g_p · Δq ≥ s` in turn, then clips
//!    it to the action space, for [`SWEEPS`] sweeps over the pairs (cyclic projections: they
//!    converge to a step satisfying every pair when one exists);
//! 3. checks the true clearance at the step's middle and end ([`ALONG`]): where either touches
//!    a wire, the step is halved, at most [`HALVINGS`] times, then not taken at all (the arm
//!    holds still at `q_l`, which is clear: the episode would have ended otherwise).
//!
//! Unchanged when no pair is violated and the step stays clear; with no wire the step is the
//! action's. Twin: `shaders/wires.wgsl` (`shield_all`).

use super::geometry::{link_clearance, pair_gradient, segment_closest, shield, Wire};
use super::reward::RewardParams;
use super::{Real, JOINTS};

/// Sweeps of cyclic projections over the pairs.
pub const SWEEPS: usize = 4;

/// Halvings of a step that touches a wire along it before it is not taken.
pub const HALVINGS: usize = 3;

/// Where along the step (as a share of it) the true clearance is checked.
pub const ALONG: [f64; 2] = [0.5, 1.0];

/// Every link–wire pair's margin (cm beyond r_L + r_O + r_safe) at the kinematics' pose and
/// its gradient over the joints: link `i` at `a`, nearest the wire at `u` from it, moves its
/// margin at `∂m/∂q_j = −(u/|u|) · (z_j × (a − p_j))` for j ≤ i (0 after, and where u = 0).
/// Ordered link by link, then wire by wire.
pub fn pair_margins<T: Real>(
    kinematics: &super::robot::Kinematics<T>,
    wires: &[Wire],
    link_radius: f64,
    safety: f64,
) -> Vec<(T, [T; JOINTS])> {
    let points = &kinematics.points;
    let mut out = Vec::with_capacity(JOINTS * wires.len());
    for i in 0..JOINTS {
        for wire in wires {
            let (o1, o2) = (super::v3::<T>(wire.from), super::v3::<T>(wire.to));
            let (a, u) = segment_closest(points[i], points[i + 1], o1, o2);
            let margin = u.norm() - T::lit(link_radius + wire.radius + safety);
            out.push((margin, pair_gradient(kinematics, i, a, u)));
        }
    }
    out
}

/// The shield of the module doc on step `dq` (rad) from `q_l` among `wires`, for the arm and
/// radii of `r`: margin `s` (cm), steps clipped to ±`limit` per joint.
pub fn shield_all<T: Real>(
    r: &RewardParams,
    q_l: &[T; JOINTS],
    wires: &[Wire],
    dq: [T; JOINTS],
    s: T,
    limit: T,
) -> [T; JOINTS] {
    let (robot, link_radius, safety) = (&r.robot, r.link_radius, r.safety_margin);
    if wires.is_empty() {
        return dq;
    }
    let pairs = pair_margins(&robot.kinematics(q_l), wires, link_radius, safety);
    let mut dq = dq;
    for _ in 0..SWEEPS {
        let mut moved = false;
        for (m, g) in &pairs {
            // Each pair's projection is the tightest-pair shield's, on that pair.
            let next = shield(*m, g, dq, s, limit);
            moved |= next != dq;
            dq = next;
        }
        if !moved {
            break;
        }
    }
    let touches = |dq: &[T; JOINTS]| {
        ALONG.iter().any(|&t| {
            let q: [T; JOINTS] = std::array::from_fn(|j| q_l[j] + T::lit(t) * dq[j]);
            link_clearance(&robot.joint_points(&q), wires, link_radius, safety).min_margin()
                < T::zero()
        })
    };
    for _ in 0..HALVINGS {
        if !touches(&dq) {
            return dq;
        }
        dq = dq.map(|x| x * T::lit(0.5));
    }
    if touches(&dq) {
        [T::zero(); JOINTS]
    } else {
        dq
    }
}

/// Why: the envelope gradient of every pair and the step checks are the module doc's; these
/// tests hold the shield to them on poses of the paper's arm.
#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{link_clearance, margin_gradient, tightest_margin, Robot};

    fn puma() -> Robot {
        Robot::puma560()
    }

    /// The paper's arm and radii (r_L = 5 cm, r_safe = 2 cm).
    fn paper() -> RewardParams {
        let r = crate::config::Config::default().reward_params();
        assert_eq!((r.link_radius, r.safety_margin), (5.0, 2.0));
        r
    }

    fn margin_at(q: &[f64; JOINTS], wires: &[Wire]) -> f64 {
        link_clearance(&puma().joint_points(q), wires, 5.0, 2.0).min_margin()
    }

    const Q: [f64; JOINTS] = [2.8369, 2.1575, 0.4422, 0.0, 0.5419, -0.3047];

    #[test]
    fn the_pairs_hold_the_tightest_margin_and_its_gradient() {
        let wires = [
            Wire {
                from: [-100.0, 30.0, 10.0],
                to: [100.0, 30.0, 10.0],
                radius: 3.0,
            },
            Wire {
                from: [-100.0, -40.0, 60.0],
                to: [100.0, 40.0, -20.0],
                radius: 2.0,
            },
        ];
        let k = puma().kinematics(&Q);
        let pairs = pair_margins(&k, &wires, 5.0, 2.0);
        assert_eq!(pairs.len(), JOINTS * 2);
        let (m, g) = tightest_margin(&k, &wires, 5.0, 2.0);
        let tight = pairs.iter().min_by(|a, b| a.0.total_cmp(&b.0)).unwrap();
        assert_eq!(tight.0, m);
        assert_eq!(tight.1, g);
        assert_eq!(margin_gradient(&k, &wires, 5.0, 2.0), g);
        // Each pair's gradient is its margin's derivative (central differences, 1e-6 rad).
        for (p, (_, g)) in pairs.iter().enumerate() {
            let (link, w) = (p / 2, p % 2);
            for j in 0..JOINTS {
                let at = |h: f64| {
                    let mut q = Q;
                    q[j] += h;
                    pair_margins(&puma().kinematics(&q), &wires, 5.0, 2.0)[link * 2 + w].0
                };
                let fd = (at(1e-6) - at(-1e-6)) / 2e-6;
                assert!(
                    (fd - g[j]).abs() < 1e-4 * (1.0 + fd.abs()),
                    "pair {p} joint {j}: {fd} vs {}",
                    g[j]
                );
            }
        }
    }

    #[test]
    fn a_clear_step_is_unchanged_and_no_wire_changes_nothing() {
        let far = [Wire {
            from: [-100.0, 300.0, 10.0],
            to: [100.0, 300.0, 10.0],
            radius: 3.0,
        }];
        let dq = [0.05, -0.05, 0.02, 0.0, 0.01, -0.03];
        assert_eq!(shield_all(&paper(), &Q, &far, dq, 1.0, 0.05), dq);
        assert_eq!(shield_all(&paper(), &Q, &[], dq, 1.0, 0.05), dq);
    }

    /// Random poses with 1–4 wires placed 0.05–3 cm beyond touching some link, random steps.
    fn cases(n: usize) -> Vec<([f64; JOINTS], Vec<Wire>, [f64; JOINTS])> {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let unit = |rng: &mut rand_chacha::ChaCha8Rng| loop {
            let v = nalgebra::Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            if v.norm() > 0.1 {
                return v.normalize();
            }
        };
        let mut out = Vec::new();
        while out.len() < n {
            let q: [f64; JOINTS] = std::array::from_fn(|_| rng.random_range(-3.0..3.0));
            let pts = puma().joint_points(&q);
            let wires: Vec<Wire> = (0..rng.random_range(1..=4))
                .filter_map(|_| {
                    let i = rng.random_range(0..JOINTS);
                    let axis = pts[i + 1] - pts[i];
                    if axis.norm() < 1.0 {
                        return None;
                    }
                    let c = pts[i] + axis * rng.random_range(0.0..1.0);
                    let n = axis.cross(&unit(&mut rng)).normalize();
                    let w = n.cross(&axis).normalize();
                    let r = rng.random_range(1.0..4.0);
                    let centre = c + n * (5.0 + r + 2.0 + rng.random_range(0.05..3.0));
                    let (a, b) = (centre - w * 100.0, centre + w * 100.0);
                    Some(Wire {
                        from: [a.x, a.y, a.z],
                        to: [b.x, b.y, b.z],
                        radius: r,
                    })
                })
                .collect();
            if wires.is_empty() || margin_at(&q, &wires) < 0.0 {
                continue;
            }
            let dq: [f64; JOINTS] = std::array::from_fn(|_| rng.random_range(-0.05..0.05));
            out.push((q, wires, dq));
        }
        out
    }

    #[test]
    fn no_shielded_step_touches_a_wire_along_it_where_the_tightest_pair_alone_lets_some_through() {
        let (s, limit) = (1.0, 0.05);
        let (mut tightest_touches, mut projected, mut violated, mut met) = (0, 0, 0, 0);
        let mut tightest_met = 0;
        for (c, (q, wires, dq)) in cases(400).into_iter().enumerate() {
            let touches = |d: &[f64; JOINTS]| {
                ALONG.iter().any(|&t| {
                    let p: [f64; JOINTS] = std::array::from_fn(|j| q[j] + t * d[j]);
                    margin_at(&p, &wires) < 0.0
                })
            };
            let out = shield_all(&paper(), &q, &wires, dq, s, limit);
            assert!(!touches(&out), "case {c}: the shielded step touches");
            assert!(
                out.iter().all(|x| x.abs() <= limit + 1e-15),
                "case {c}: {out:?}"
            );
            // Not halved: every pair's first-order margin is (nearly) s or more.
            let k = puma().kinematics(&q);
            let worst = |d: &[f64; JOINTS]| {
                pair_margins(&k, &wires, 5.0, 2.0)
                    .iter()
                    .map(|(m, g)| m + (0..JOINTS).map(|j| g[j] * d[j]).sum::<f64>())
                    .fold(f64::INFINITY, f64::min)
            };
            if worst(&dq) < s {
                violated += 1;
                met += usize::from(worst(&out) >= s - 0.01);
            }
            projected += usize::from(out != dq);
            let (m, g) = tightest_margin(&k, &wires, 5.0, 2.0);
            let one = crate::model::shield(m, &g, dq, s, limit);
            tightest_touches += usize::from(touches(&one));
            if worst(&dq) < s {
                tightest_met += usize::from(worst(&one) >= s - 0.01);
            }
        }
        // Seed 7: 182 of 400 steps break some pair's first-order margin; after the shield 138
        // keep every pair's (within 0.01 cm), after the tightest pair's alone 110; 13 of the
        // latter touch a wire along the step, none of these.
        assert!(
            met > tightest_met && met * 2 > violated,
            "every pair: {met} of {violated} met, the tightest alone {tightest_met}"
        );
        assert!(
            projected > 40,
            "the cases exercise the shield: {projected} of 400 moved"
        );
        assert!(
            tightest_touches > 0,
            "the cases hold steps the tightest-pair shield lets touch a wire"
        );
    }

    #[test]
    fn a_step_that_touches_along_it_is_halved_or_not_taken() {
        // With s far below every margin no projection acts: only the check along the step.
        for (c, (q, wires, dq)) in cases(200).into_iter().enumerate() {
            let out = shield_all(&paper(), &q, &wires, dq, -1e9, 0.05);
            let ratio = if dq[0] != 0.0 { out[0] / dq[0] } else { 1.0 };
            assert!(
                [0.0, 0.125, 0.25, 0.5, 1.0]
                    .iter()
                    .any(|r| (ratio - r).abs() < 1e-12),
                "case {c}: halved or not taken, not {ratio}"
            );
            for j in 0..JOINTS {
                assert!((out[j] - ratio * dq[j]).abs() < 1e-15, "case {c} joint {j}");
            }
        }
    }
}
