//! The lane type: 16 float32 values, every operation a loop over the lanes that the compiler
//! turns into vector instructions of the target it is compiled for ([`super::Isa`]).
//!
//! Masks are [`M`], one `bool` a lane. `sin_cos` is the Cephes single-precision polynomial pair
//! on a three-part Cody–Waite reduction by π/2 (about 1 ulp for |x| < 10⁴ rad, far beyond any
//! joint range).

use std::ops::{Add, AddAssign, Div, Mul, Neg, Not, Sub, SubAssign};

/// Items per block: the lanes of [`F`].
pub const LANES: usize = 16;

/// 16 float32 lanes.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C, align(64))]
pub struct F(pub [f32; LANES]);

/// A lane mask.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct M(pub [bool; LANES]);

macro_rules! lanewise {
    ($($name:ident, $assign:ident, $op:tt, $fn:ident, $afn:ident;)*) => {$(
        impl $name for F {
            type Output = F;
            #[inline(always)]
            fn $fn(self, o: F) -> F {
                let mut r = self;
                for l in 0..LANES {
                    r.0[l] = self.0[l] $op o.0[l];
                }
                r
            }
        }
        impl $name<f32> for F {
            type Output = F;
            #[inline(always)]
            fn $fn(self, o: f32) -> F {
                self $op F::splat(o)
            }
        }
    )*};
}
lanewise! {
    Add, AddAssign, +, add, add_assign;
    Sub, SubAssign, -, sub, sub_assign;
    Mul, MulAssign, *, mul, mul_assign;
    Div, DivAssign, /, div, div_assign;
}

impl AddAssign for F {
    #[inline(always)]
    fn add_assign(&mut self, o: F) {
        *self = *self + o;
    }
}

impl SubAssign for F {
    #[inline(always)]
    fn sub_assign(&mut self, o: F) {
        *self = *self - o;
    }
}

impl Neg for F {
    type Output = F;
    #[inline(always)]
    fn neg(self) -> F {
        let mut r = self;
        for l in 0..LANES {
            r.0[l] = -self.0[l];
        }
        r
    }
}

impl F {
    /// Every lane `x`.
    #[inline(always)]
    pub const fn splat(x: f32) -> F {
        F([x; LANES])
    }

    /// Every lane 0.
    #[inline(always)]
    pub const fn zero() -> F {
        F([0.0; LANES])
    }

    /// Lane l is `l as f32`.
    #[inline(always)]
    pub fn iota() -> F {
        let mut r = F::zero();
        for l in 0..LANES {
            r.0[l] = l as f32;
        }
        r
    }

    /// `self · b + c`, fused (one rounding).
    #[inline(always)]
    pub fn mul_add(self, b: F, c: F) -> F {
        let mut r = self;
        for l in 0..LANES {
            r.0[l] = self.0[l].mul_add(b.0[l], c.0[l]);
        }
        r
    }

    /// `c − self · b`, fused.
    #[inline(always)]
    pub fn neg_mul_add(self, b: F, c: F) -> F {
        let mut r = self;
        for l in 0..LANES {
            r.0[l] = (-self.0[l]).mul_add(b.0[l], c.0[l]);
        }
        r
    }

    /// Lane-wise minimum (`self` where either is NaN is not relied on).
    #[inline(always)]
    pub fn min(self, o: F) -> F {
        let mut r = self;
        for l in 0..LANES {
            if o.0[l] < self.0[l] {
                r.0[l] = o.0[l];
            }
        }
        r
    }

    /// Lane-wise maximum.
    #[inline(always)]
    pub fn max(self, o: F) -> F {
        let mut r = self;
        for l in 0..LANES {
            if o.0[l] > self.0[l] {
                r.0[l] = o.0[l];
            }
        }
        r
    }

    /// Clamped to `[lo, hi]` lane by lane.
    #[inline(always)]
    pub fn clamp(self, lo: F, hi: F) -> F {
        self.max(lo).min(hi)
    }

    /// |x|.
    #[inline(always)]
    pub fn abs(self) -> F {
        let mut r = self;
        for l in 0..LANES {
            r.0[l] = self.0[l].abs();
        }
        r
    }

    /// √x (IEEE, correctly rounded).
    #[inline(always)]
    pub fn sqrt(self) -> F {
        let mut r = self;
        for l in 0..LANES {
            r.0[l] = self.0[l].sqrt();
        }
        r
    }

    /// `self < o` lane by lane.
    #[inline(always)]
    pub fn lt(self, o: F) -> M {
        let mut m = M([false; LANES]);
        for l in 0..LANES {
            m.0[l] = self.0[l] < o.0[l];
        }
        m
    }

    /// `self <= o` lane by lane.
    #[inline(always)]
    pub fn le(self, o: F) -> M {
        o.ge(self)
    }

    /// `self > o` lane by lane.
    #[inline(always)]
    pub fn gt(self, o: F) -> M {
        o.lt(self)
    }

    /// `self >= o` lane by lane.
    #[inline(always)]
    pub fn ge(self, o: F) -> M {
        let mut m = M([false; LANES]);
        for l in 0..LANES {
            m.0[l] = self.0[l] >= o.0[l];
        }
        m
    }

    /// The lanes shifted up by one, `first` into lane 0: lane l is lane l − 1 of `self`.
    #[inline(always)]
    pub fn shift_in(self, first: f32) -> F {
        let mut r = F::splat(first);
        for l in 1..LANES {
            r.0[l] = self.0[l - 1];
        }
        r
    }

    /// Lane sum in lane order.
    #[inline(always)]
    pub fn sum(self) -> f32 {
        let mut s = 0.0;
        for l in 0..LANES {
            s += self.0[l];
        }
        s
    }

    /// The smallest lane (in lane order, the first of equal ones).
    #[inline(always)]
    pub fn min_lane(self) -> f32 {
        let mut s = self.0[0];
        for l in 1..LANES {
            if self.0[l] < s {
                s = self.0[l];
            }
        }
        s
    }

    /// `(sin x, cos x)`.
    #[inline(always)]
    pub fn sin_cos(self) -> (F, F) {
        // x = j·π/2 + y with |y| ≤ π/4, π/2 in three parts so that j·part is exact.
        const TWO_OVER_PI: f32 = std::f32::consts::FRAC_2_PI;
        const P1: f32 = 1.570_312_5;
        const P2: f32 = 4.837_513e-4;
        const P3: f32 = 7.549_79e-8;
        let (mut s, mut c) = (self, self);
        for l in 0..LANES {
            let x = self.0[l];
            // Round x·2/π to the nearest integer j by the 1.5·2²³ shift (exact for |x| < 2²²):
            // the shifted float's low mantissa bits are j (mod 4 as well for negative j).
            const SHIFT: f32 = 12_582_912.0;
            let shifted = x * TWO_OVER_PI + SHIFT;
            let bits = shifted.to_bits();
            let j = shifted - SHIFT;
            let y = (-j).mul_add(P1, x);
            let y = (-j).mul_add(P2, y);
            let y = (-j).mul_add(P3, y);
            let z = y * y;
            let sp = (-1.951_529_6e-4f32)
                .mul_add(z, 8.332_161e-3)
                .mul_add(z, -1.666_665_5e-1);
            let sy = (sp * z).mul_add(y, y);
            let cp = 2.443_315_7e-5f32
                .mul_add(z, -1.388_731_6e-3)
                .mul_add(z, 4.166_664_6e-2);
            let cy = (cp * z).mul_add(z, (-0.5f32).mul_add(z, 1.0));
            // Odd quadrants swap sin and cos; quadrants 2, 3 negate sin, 1, 2 negate cos.
            let odd = 0u32.wrapping_sub(bits & 1);
            let (sb, cb) = (sy.to_bits(), cy.to_bits());
            let sv = (cb & odd) | (sb & !odd);
            let cv = (sb & odd) | (cb & !odd);
            s.0[l] = f32::from_bits(sv ^ ((bits & 2) << 30));
            c.0[l] = f32::from_bits(cv ^ ((bits.wrapping_add(1) & 2) << 30));
        }
        (s, c)
    }
}

impl Not for M {
    type Output = M;
    /// Lane-wise not.
    #[inline(always)]
    fn not(self) -> M {
        let mut r = self;
        for l in 0..LANES {
            r.0[l] = !r.0[l];
        }
        r
    }
}

impl M {
    /// No lane set.
    #[inline(always)]
    pub const fn none() -> M {
        M([false; LANES])
    }

    /// Whether lane `l` is set.
    #[inline(always)]
    pub fn lane(self, l: usize) -> bool {
        self.0[l]
    }

    /// Lane-wise choice: `a` where the mask is set, else `b`.
    #[inline(always)]
    pub fn select(self, a: F, b: F) -> F {
        let mut r = b;
        for l in 0..LANES {
            if self.0[l] {
                r.0[l] = a.0[l];
            }
        }
        r
    }

    /// Whether any lane is set.
    #[inline(always)]
    pub fn any(self) -> bool {
        let mut a = false;
        for l in 0..LANES {
            a |= self.0[l];
        }
        a
    }

    /// Lane-wise or.
    #[inline(always)]
    pub fn or(self, o: M) -> M {
        let mut r = self;
        for l in 0..LANES {
            r.0[l] |= o.0[l];
        }
        r
    }

    /// Lane-wise and.
    #[inline(always)]
    pub fn and(self, o: M) -> M {
        let mut r = self;
        for l in 0..LANES {
            r.0[l] &= o.0[l];
        }
        r
    }

    /// The first `n` lanes set.
    #[inline(always)]
    pub fn first(n: usize) -> M {
        let mut r = M([false; LANES]);
        for l in 0..LANES {
            r.0[l] = l < n;
        }
        r
    }
}

/// Writes a block's `fields` (16 lanes each) as rows: lane l's values go to
/// `rows[l * fields.len()..(l + 1) * fields.len()]`, for the first `lanes` lanes. With AVX2
/// (`isa` Avx2 or Avx512) full blocks go through 8 × 8 register transposes.
pub fn transpose_rows(isa: super::Isa, fields: &[F], rows: &mut [f32], lanes: usize) {
    let w = fields.len();
    assert!(rows.len() >= lanes * w, "room for {lanes} rows of {w}");
    #[cfg(target_arch = "x86_64")]
    if lanes == LANES && isa != super::Isa::Portable && isa.is_available() {
        // SAFETY: AVX2 is available (checked above), and every load and store is in bounds:
        // fields f..f+8 < w, lanes 8h..8h+8 ≤ 16, rows (8h + k)·w + f + 8 ≤ 16·w.
        unsafe { transpose_avx2(fields, rows) };
        return;
    }
    let _ = isa;
    for (l, row) in (0..LANES).take(lanes).zip(rows.chunks_exact_mut(w)) {
        for (v, field) in row.iter_mut().zip(fields) {
            *v = field.0[l];
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn transpose_avx2(fields: &[F], rows: &mut [f32]) {
    use std::arch::x86_64::*;
    let w = fields.len();
    let groups = w / 8;
    for h in 0..2 {
        for g in 0..groups {
            let f = 8 * g;
            let r: [__m256; 8] =
                std::array::from_fn(|i| _mm256_loadu_ps(fields[f + i].0.as_ptr().add(8 * h)));
            let t0 = _mm256_unpacklo_ps(r[0], r[1]);
            let t1 = _mm256_unpackhi_ps(r[0], r[1]);
            let t2 = _mm256_unpacklo_ps(r[2], r[3]);
            let t3 = _mm256_unpackhi_ps(r[2], r[3]);
            let t4 = _mm256_unpacklo_ps(r[4], r[5]);
            let t5 = _mm256_unpackhi_ps(r[4], r[5]);
            let t6 = _mm256_unpacklo_ps(r[6], r[7]);
            let t7 = _mm256_unpackhi_ps(r[6], r[7]);
            let u0 = _mm256_shuffle_ps::<0x44>(t0, t2);
            let u1 = _mm256_shuffle_ps::<0xEE>(t0, t2);
            let u2 = _mm256_shuffle_ps::<0x44>(t1, t3);
            let u3 = _mm256_shuffle_ps::<0xEE>(t1, t3);
            let u4 = _mm256_shuffle_ps::<0x44>(t4, t6);
            let u5 = _mm256_shuffle_ps::<0xEE>(t4, t6);
            let u6 = _mm256_shuffle_ps::<0x44>(t5, t7);
            let u7 = _mm256_shuffle_ps::<0xEE>(t5, t7);
            let o = [
                _mm256_permute2f128_ps::<0x20>(u0, u4),
                _mm256_permute2f128_ps::<0x20>(u1, u5),
                _mm256_permute2f128_ps::<0x20>(u2, u6),
                _mm256_permute2f128_ps::<0x20>(u3, u7),
                _mm256_permute2f128_ps::<0x31>(u0, u4),
                _mm256_permute2f128_ps::<0x31>(u1, u5),
                _mm256_permute2f128_ps::<0x31>(u2, u6),
                _mm256_permute2f128_ps::<0x31>(u3, u7),
            ];
            for (k, v) in o.iter().enumerate() {
                _mm256_storeu_ps(rows.as_mut_ptr().add((8 * h + k) * w + f), *v);
            }
        }
        for l in 8 * h..8 * h + 8 {
            for f in 8 * groups..w {
                rows[l * w + f] = fields[f].0[l];
            }
        }
    }
}
