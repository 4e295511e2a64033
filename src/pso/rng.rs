//! Counter-based random numbers, identical on the CPU and in WGSL (`shaders/common.wgsl`,
//! `rand_u32` / `rand_unit`): a PCG hash chained over a 64-bit seed and three counters. Every
//! `(seed, a, b, c)` names one value, so a swarm's random factors do not depend on how the work
//! is split across threads or devices.

/// One PCG (RXS-M-XS) output step as a hash.
pub fn pcg_hash(v: u32) -> u32 {
    let state = v.wrapping_mul(747_796_405).wrapping_add(2_891_336_453);
    let word = ((state >> ((state >> 28) + 4)) ^ state).wrapping_mul(277_803_737);
    (word >> 22) ^ word
}

/// The random word of `(seed, a, b, c)`.
pub fn rand_u32(seed: u64, a: u32, b: u32, c: u32) -> u32 {
    let (lo, hi) = (seed as u32, (seed >> 32) as u32);
    pcg_hash(lo ^ pcg_hash(hi ^ pcg_hash(a ^ pcg_hash(b ^ pcg_hash(c)))))
}

/// Uniform in [0, 1) with 24 random bits (exact in float32).
pub fn rand_unit(seed: u64, a: u32, b: u32, c: u32) -> f32 {
    (rand_u32(seed, a, b, c) >> 8) as f32 * (1.0 / 16_777_216.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniform_and_decorrelated() {
        // Mean and variance of U(0,1) over 200k draws, and no correlation between neighbours.
        let n = 200_000u32;
        let xs: Vec<f64> = (0..n).map(|i| rand_unit(42, 1, i, 3) as f64).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n as f64;
        let cov = xs
            .windows(2)
            .map(|w| (w[0] - mean) * (w[1] - mean))
            .sum::<f64>()
            / n as f64;
        assert!((mean - 0.5).abs() < 0.005, "{mean}");
        assert!((var - 1.0 / 12.0).abs() < 0.002, "{var}");
        assert!(cov.abs() < 0.002, "{cov}");
        assert!(xs.iter().all(|&x| (0.0..1.0).contains(&x)));
        // Other counters and other seeds give other streams.
        assert_ne!(rand_u32(42, 1, 0, 3), rand_u32(42, 2, 0, 3));
        assert_ne!(rand_u32(42, 1, 0, 3), rand_u32(43, 1, 0, 3));
        assert_ne!(rand_u32(42, 1, 0, 3), rand_u32(42 | 1 << 40, 1, 0, 3));
    }
}
