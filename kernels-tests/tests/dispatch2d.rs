//! The 2-D dispatch path (a launch of more workgroups than one dimension allows), reached with
//! small inputs by lowering the per-dimension limit launches are planned with (its own test
//! binary: the limit is process-wide). Every item must still be computed exactly once, with
//! the same tolerances as the kernels' own tests: outputs are poisoned by the launchers, so an
//! item the 2-D indexing skips is a NaN mismatch.

use kernels_tests::{assert_no_mismatch, close, ctx, random_configs, rng};
use psac::gpu::{dispatch_size, plan_launches_with_groups_per_dim, WORKGROUP_SIZE};
use psac::kernels::{FkKernel, SegdistKernel};
use psac::model::{segment_distance, Robot, V3};
use rand::Rng;

#[test]
fn kernels_cover_every_item_on_the_2d_path() {
    plan_launches_with_groups_per_dim(5);
    // 2,000 items: 32 workgroups of 64 as 5 × 7 (three workgroups past the end idle) ...
    let n = 2_000usize;
    assert_eq!(dispatch_size(n as u32), (5, 7));
    // ... and a count that fills the last row exactly, and one a single item past it.
    for m in [
        35 * WORKGROUP_SIZE as usize,
        35 * WORKGROUP_SIZE as usize + 1,
        n,
    ] {
        let (x, y) = dispatch_size(m as u32);
        assert!(y > 1 && x <= 5, "{m}: {x} × {y}");
        let mut r = rng(0x2d + m as u64);
        let robot = Robot::puma560();
        let q = random_configs(&mut r, m);
        let out = FkKernel::new(ctx()).run(ctx(), &robot, &q);
        assert_eq!(out.len(), m);
        let mut bad = Vec::new();
        for (i, (qi, got)) in q.iter().zip(&out).enumerate() {
            let want = robot.joint_points(&qi.map(|x| x as f64));
            for k in 0..7 {
                for c in 0..3 {
                    if !close(got[k][c], want[k][c], 1e-3, 0.0) {
                        bad.push((i, k, c, got[k][c], want[k][c]));
                    }
                }
            }
        }
        assert_no_mismatch(&bad);
        let pairs: Vec<[[f32; 3]; 4]> = (0..m)
            .map(|_| std::array::from_fn(|_| std::array::from_fn(|_| r.random_range(-50.0..50.0))))
            .collect();
        let got = SegdistKernel::new(ctx()).run(ctx(), &pairs);
        let v = |p: [f32; 3]| V3::new(p[0] as f64, p[1] as f64, p[2] as f64);
        let bad: Vec<(usize, f32, f64)> = pairs
            .iter()
            .zip(&got)
            .enumerate()
            .filter_map(|(i, (p, &g))| {
                let w = segment_distance(v(p[0]), v(p[1]), v(p[2]), v(p[3]));
                (!close(g, w, 1e-3, 1e-5)).then_some((i, g, w))
            })
            .collect();
        assert_no_mismatch(&bad);
    }
}
