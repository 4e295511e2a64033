//! `fk` kernel vs the float64 model (src/model/robot.rs).
//! Tolerance: 1e-3 cm per coordinate (float32 on a reach of ~100 cm; typical error ~1e-5).

use kernels_tests::{assert_no_mismatch, close, ctx, random_configs, rng, SIZES};
use psac::kernels::FkKernel;
use psac::model::Robot;
use rand::Rng;
use rayon::prelude::*;

fn check(robot: &Robot, q: &[[f32; 6]]) {
    let out = FkKernel::new(ctx()).run(ctx(), robot, q);
    assert_eq!(out.len(), q.len());
    let bad: Vec<String> = q
        .par_iter()
        .zip(&out)
        .enumerate()
        .filter_map(|(i, (qi, got))| {
            let want = robot.joint_points(&qi.map(|x| x as f64));
            for k in 0..7 {
                for c in 0..3 {
                    if !close(got[k][c], want[k][c], 1e-3, 0.0) {
                        return Some(format!(
                            "item {i} q {qi:?} p{k}[{c}]: {} vs {}",
                            got[k][c], want[k][c]
                        ));
                    }
                }
            }
            None
        })
        .collect();
    assert_no_mismatch(&bad);
}

fn hard_cases() -> Vec<[f32; 6]> {
    use std::f32::consts::{FRAC_PI_2, PI, TAU};
    vec![
        [0.0; 6],                                        // zero pose
        [2.8369, 2.1575, 0.4422, 0.0, 0.5419, -0.3047],  // the paper's start
        [4.4077, 2.1575, 0.4422, 0.0, 0.5419, 1.2661],   // the paper's goal
        [0.3, 1.0, -1.0, 0.5, 0.0, 0.2],                 // wrist singularity (q5 = 0)
        [0.0, FRAC_PI_2, -FRAC_PI_2, 0.0, 0.0, 0.0],     // arm stretched
        [PI, -PI, PI, -PI, PI, -PI],                     // ±π
        [TAU - 1e-4, -TAU + 1e-4, 6.2, -6.2, 6.0, -6.0], // at the joint limits
        [12.0, -12.5, 9.0, -20.0, 15.0, 30.0],           // far outside (range reduction)
    ]
}

#[test]
fn fk_should_match_reference_on_hard_cases() {
    check(&Robot::puma560(), &hard_cases());
}

#[test]
fn fk_should_match_reference_at_every_size() {
    let mut rng = rng(1);
    let robot = Robot::puma560();
    for n in SIZES {
        let q = random_configs(&mut rng, n);
        check(&robot, &q);
    }
}

#[test]
fn fk_uses_the_configured_table() {
    // Another arm (random DH rows and offsets): the table is data, not shader constants.
    let mut rng = rng(2);
    let mut robot = Robot::puma560();
    for row in robot.dh.iter_mut() {
        row.alpha = rng.random_range(-3.1..3.1);
        row.a = rng.random_range(-40.0..40.0);
        row.d = rng.random_range(-40.0..40.0);
        row.offset = rng.random_range(-1.0..1.0);
    }
    let q: Vec<[f32; 6]> = (0..1000)
        .map(|_| std::array::from_fn(|_| rng.random_range(-6.0..6.0f32)))
        .collect();
    check(&robot, &q);
}
