//! `segdist` kernel vs the float64 model (src/model/geometry.rs, `segment_distance`), on the
//! hard cases (parallel, anti-parallel, collinear, zero-length, crossing, nearly parallel) and
//! fresh random pairs at every size. The reference gets the same f32 inputs (as f64).
//! Tolerance: 1e-3 cm absolute or 1e-5 relative. The same for the vector mode against
//! `segment_vector` (2e-3 cm + 1e-3 of the length per component; see `check_vectors`).

use kernels_tests::{assert_no_mismatch, close, ctx, rng, SIZES};
use psac::kernels::segdist::SegmentPair;
use psac::kernels::SegdistKernel;
use psac::model::{segment_distance, segment_vector, V3};
use rand::Rng;
use rayon::prelude::*;

fn v(p: [f32; 3]) -> V3<f64> {
    V3::new(p[0] as f64, p[1] as f64, p[2] as f64)
}

fn check(pairs: &[SegmentPair]) {
    let out = SegdistKernel::new(ctx()).run(ctx(), pairs);
    assert_eq!(out.len(), pairs.len());
    let bad: Vec<String> = pairs
        .par_iter()
        .zip(&out)
        .enumerate()
        .filter_map(|(i, (p, &got))| {
            let want = segment_distance(v(p[0]), v(p[1]), v(p[2]), v(p[3]));
            (!close(got, want, 1e-3, 1e-5)).then(|| format!("pair {i} {p:?}: {got} vs {want}"))
        })
        .collect();
    assert_no_mismatch(&bad);
}

fn hard_cases() -> Vec<SegmentPair> {
    vec![
        [[0., 0., 0.], [10., 0., 0.], [2., 3., 4.], [12., 3., 4.]], // parallel, overlapping
        [[0., 0., 0.], [10., 0., 0.], [12., 3., 4.], [2., 3., 4.]], // anti-parallel
        [[0., 0., 0.], [10., 0., 0.], [15., 3., 0.], [25., 3., 0.]], // parallel, disjoint
        [[0., 0., 0.], [10., 0., 0.], [5., 0., 0.], [15., 0., 0.]], // collinear, overlapping
        [[0., 0., 0.], [10., 0., 0.], [13., 0., 0.], [20., 0., 0.]], // collinear, disjoint
        [[5., 4., 0.], [5., 4., 0.], [0., 0., 0.], [10., 0., 0.]],  // point vs segment
        [[13., 4., 0.], [13., 4., 0.], [0., 0., 0.], [10., 0., 0.]], // point beyond the end
        [[1., 2., 3.], [1., 2., 3.], [4., 6., 3.], [4., 6., 3.]],   // point vs point
        [[-1., 0., 0.], [1., 0., 0.], [0., -1., 0.], [0., 1., 0.]], // crossing
        [[-1., 0., 0.], [1., 0., 0.], [0., -1., 2.5], [0., 1., 2.5]], // skew, interior
        [[0., 0., 0.], [1., 0., 0.], [3., -1., 0.], [3., 1., 0.]],  // T shape
        [
            [-50., 0., 10.],
            [50., 0., 10.],
            [-100., 30., 10.],
            [100., 30., 10.],
        ], // the paper's wire
        [
            [0., 0., 0.],
            [100., 0., 0.],
            [0., 1., 0.],
            [100., 1.001, 0.],
        ], // nearly parallel
        [
            [0., 0., 0.],
            [100., 0.01, 0.],
            [50., -1., 0.5],
            [150., -0.99, 0.5],
        ], // nearly parallel, skew
    ]
}

#[test]
fn segdist_should_match_reference_on_hard_cases() {
    check(&hard_cases());
}

/// `n` fresh random pairs in ±80 cm: every fourth parallel, every fourth + 1 a point.
fn random_pairs(rng: &mut impl Rng, n: usize) -> Vec<SegmentPair> {
    (0..n)
        .map(|k| {
            let mut p = || -> [f32; 3] { std::array::from_fn(|_| rng.random_range(-80.0..80.0)) };
            let (a, b, c, mut d) = (p(), p(), p(), p());
            match k % 4 {
                1 => d = std::array::from_fn(|i| c[i] + 0.5 * (b[i] - a[i])), // parallel
                2 => d = c,                                                   // a point
                _ => {}
            }
            [a, b, c, d]
        })
        .collect()
}

#[test]
fn segdist_should_match_reference_at_every_size() {
    let mut rng = rng(6);
    for n in SIZES {
        let pairs = random_pairs(&mut rng, n);
        check(&pairs);
    }
}

/// The vector mode against `segment_vector`: each component within 2e-3 cm + 1e-3 of the
/// length. Where the closest points are not unique (parallel pairs) the vector still is, so
/// every case has one answer; but where two candidates' squared lengths agree to float32's
/// precision (|Δ|² below ~2·2⁻²³·d²) the kernel may keep the other, and by the strong
/// convexity of |·|² the two differ by at most d·√(2·2⁻²³) ≈ 5e-4·d.
fn check_vectors(pairs: &[SegmentPair]) {
    let out = SegdistKernel::new(ctx()).run_vectors(ctx(), pairs);
    assert_eq!(out.len(), pairs.len());
    let bad: Vec<String> = pairs
        .par_iter()
        .zip(&out)
        .enumerate()
        .filter_map(|(i, (p, got))| {
            let want = segment_vector(v(p[0]), v(p[1]), v(p[2]), v(p[3]));
            let tol = 2e-3 + 1e-3 * want.norm();
            let off = (0..3).any(|c| !close(got[c], want[c], tol, 0.0));
            off.then(|| format!("pair {i} {p:?}: {got:?} vs {want:?}"))
        })
        .collect();
    assert_no_mismatch(&bad);
}

#[test]
fn segdist_vectors_should_match_reference_on_hard_cases_and_random_pairs() {
    check_vectors(&hard_cases());
    let mut rng = rng(7);
    for n in SIZES {
        let pairs = random_pairs(&mut rng, n);
        check_vectors(&pairs);
    }
}
