//! The optimiser's element-wise steps in one pass on the CPU backend (burn flex): Adam and
//! Polyak averaging as burn ops are 14 and 3 passes over every parameter, each allocating its
//! result, which on flex cost more than the matmuls of a small layer. Here each parameter's
//! step is one loop over its elements (a burn backend extension: the flex primitive's
//! storage, reached through [`Tensor::try_into_primitive`]), computing exactly the burn ops'
//! float32 expressions in the same order, so that both paths give the same bits (tested). The
//! other backends (a GPU) keep the burn ops, which their fusion already merges.

use super::adam::{BETA1, BETA2, EPS};
use burn::backend::flex::FlexTensor;
use burn::backend::Flex;
use burn::tensor::{Device, Tensor};

/// Whether `t` lives on the CPU backend, where the fused steps apply.
pub fn on_flex(t: &Tensor<3>) -> bool {
    t.device() == Device::flex()
}

/// The flex primitive of a float32 tensor on flex, contiguous from offset 0 (copied if not).
fn primitive(t: Tensor<3>) -> FlexTensor {
    let f = t
        .try_into_primitive::<Flex>()
        .expect("a float tensor on the flex device");
    match f.layout().contiguous_offsets() {
        Some((0, end)) if end == f.layout().shape().num_elements() => f,
        _ => f.to_contiguous(),
    }
}

/// Back to a burn tensor.
fn tensor(f: FlexTensor) -> Tensor<3> {
    Tensor::from_primitive::<Flex>(f)
}

/// The per-member values of `[M, 1, 1]` and the elements per member of a `[M, ..]` tensor.
fn per_member(scalars: Tensor<3>, t: &FlexTensor) -> (Vec<f32>, usize) {
    let s = primitive(scalars);
    let values = s.storage::<f32>()[..s.layout().shape().num_elements()].to_vec();
    let n = t.layout().shape().num_elements();
    let per = n / values.len().max(1);
    (values, per)
}

/// One Adam step of a parameter `[M, ..]` in one pass, with Adam's β₁, β₂, ε, the per-member
/// `lr: [M, 1, 1]` and the step's bias corrections `(1 − β₁ᵗ, 1 − β₂ᵗ)`: the same float32
/// expressions as [`super::adam::Adam::moved_ops`] (the parts' gradients summed in order),
/// written into `p`, `m` and `v` (in place where each is held once, else into a copy).
pub fn adam(
    p: Tensor<3>,
    grads: Vec<Tensor<3>>,
    (m, v): (Tensor<3>, Tensor<3>),
    lr: Tensor<3>,
    (bc1, bc2): (f32, f32),
) -> (Tensor<3>, Tensor<3>, Tensor<3>) {
    let (mut p, mut m, mut v) = (primitive(p), primitive(m), primitive(v));
    let grads: Vec<FlexTensor> = grads.into_iter().map(primitive).collect();
    let (lr, per) = per_member(lr, &p);
    let n = p.layout().shape().num_elements();
    let k = BiasCorrections { bc1, bc2 };
    {
        let ps = &mut p.storage_mut::<f32>()[..n];
        let ms = &mut m.storage_mut::<f32>()[..n];
        let vs = &mut v.storage_mut::<f32>()[..n];
        let gs: Vec<&[f32]> = grads.iter().map(|g| &g.storage::<f32>()[..n]).collect();
        // Beyond two parts, all are summed first, in order (the ops path's order).
        let summed: Option<Vec<f32>> = (gs.len() > 2).then(|| {
            let mut sum = gs[0].to_vec();
            for other in &gs[1..] {
                sum.iter_mut().zip(other.iter()).for_each(|(a, b)| *a += *b);
            }
            sum
        });
        let (first, second) = match &summed {
            Some(sum) => (sum.as_slice(), None),
            None => (gs[0], gs.get(1).copied()),
        };
        for (member, &rate) in lr.iter().enumerate() {
            let r = member * per..(member + 1) * per;
            let g = Grad {
                first: &first[r.clone()],
                second: second.map(|s| &s[r.clone()]),
            };
            let slices = AdamSlices {
                p: &mut ps[r.clone()],
                m: &mut ms[r.clone()],
                v: &mut vs[r],
                g,
            };
            adam_slice(slices, rate, &k);
        }
    }
    (tensor(p), tensor(m), tensor(v))
}

/// Polyak averaging `θ' ← θ' + (θ − θ') τ` of one parameter `[M, ..]` in one pass, with a
/// per-member `tau: [M, 1, 1]`: the same float32 expression as the burn ops of
/// [`super::net::polyak_ops`].
pub fn polyak(target: Tensor<3>, online: &Tensor<3>, tau: &Tensor<3>) -> Tensor<3> {
    let mut t = primitive(target);
    let o = primitive(online.clone());
    let (tau, per) = per_member(tau.clone(), &t);
    let n = t.layout().shape().num_elements();
    {
        let os = &o.storage::<f32>()[..n];
        let ts = &mut t.storage_mut::<f32>()[..n];
        for (member, &rate) in tau.iter().enumerate() {
            let r = member * per..(member + 1) * per;
            polyak_slice(&mut ts[r.clone()], &os[r], rate);
        }
    }
    tensor(t)
}

/// 1 − β₁ and 1 − β₂ in float32, as the ops path computes them.
const C1: f32 = 1.0 - BETA1;
const C2: f32 = 1.0 - BETA2;

/// The bias corrections `(1 − β₁ᵗ, 1 − β₂ᵗ)` of one step.
struct BiasCorrections {
    bc1: f32,
    bc2: f32,
}

/// A gradient over a member's elements: one part's, or the sum of two (`first + second`,
/// summed in the loop, as the ops path adds them).
#[derive(Clone, Copy)]
struct Grad<'a> {
    first: &'a [f32],
    second: Option<&'a [f32]>,
}

/// One member's elements of an Adam step: the parameter, its moments and its gradient.
struct AdamSlices<'a> {
    p: &'a mut [f32],
    m: &'a mut [f32],
    v: &'a mut [f32],
    g: Grad<'a>,
}

/// Adam over one member's elements, with the widest vectors this CPU has (the same IEEE
/// operations in the same order at any width, so the same bits).
fn adam_slice(s: AdamSlices, lr: f32, k: &BiasCorrections) {
    #[inline(always)]
    fn step(p: &mut f32, m: &mut f32, v: &mut f32, g: f32, lr: f32, k: &BiasCorrections) {
        let mi = flushed(*m * BETA1 + g * C1);
        let vi = flushed(*v * BETA2 + (g * g) * C2);
        let denom = (vi / k.bc2).sqrt() + EPS;
        *p -= ((mi / k.bc1) / denom) * lr;
        *m = mi;
        *v = vi;
    }
    #[inline(always)]
    fn kernel(s: AdamSlices, lr: f32, k: &BiasCorrections) {
        let pmv = s.p.iter_mut().zip(s.m.iter_mut()).zip(s.v.iter_mut());
        match s.g.second {
            None => {
                for (((p, m), v), &g) in pmv.zip(s.g.first) {
                    step(p, m, v, g, lr, k);
                }
            }
            Some(second) => {
                for ((((p, m), v), &a), &b) in pmv.zip(s.g.first).zip(second) {
                    step(p, m, v, a + b, lr, k);
                }
            }
        }
    }
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx512f")]
        unsafe fn wide(s: AdamSlices, lr: f32, k: &BiasCorrections) {
            kernel(s, lr, k)
        }
        #[target_feature(enable = "avx2")]
        unsafe fn avx2(s: AdamSlices, lr: f32, k: &BiasCorrections) {
            kernel(s, lr, k)
        }
        if std::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512F (checked above).
            return unsafe { wide(s, lr, k) };
        }
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked above).
            return unsafe { avx2(s, lr, k) };
        }
    }
    kernel(s, lr, k)
}

/// `x`, or 0 where `x` is subnormal (as [`super::adam::flushed`]).
#[inline(always)]
fn flushed(x: f32) -> f32 {
    if x.abs() < f32::MIN_POSITIVE {
        0.0
    } else {
        x
    }
}

/// `t ← t + (o − t) τ` over one member's elements (vectorised like [`adam_slice`]).
fn polyak_slice(t: &mut [f32], o: &[f32], tau: f32) {
    #[inline(always)]
    fn kernel(t: &mut [f32], o: &[f32], tau: f32) {
        for (t, &o) in t.iter_mut().zip(o) {
            *t += (o - *t) * tau;
        }
    }
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx512f")]
        unsafe fn wide(t: &mut [f32], o: &[f32], tau: f32) {
            kernel(t, o, tau)
        }
        if std::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512F (checked above).
            return unsafe { wide(t, o, tau) };
        }
    }
    kernel(t, o, tau)
}
