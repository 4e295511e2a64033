//! A sharded update on the CPU: the minibatch cut into parts, each part's graph on one thread
//! of a shared two-thread pool, the parts' gradients summed, and Adam's step in parallel
//! groups.

use super::adam::Adam;
use super::{Batch, Noise};
use burn::tensor::Tensor;

/// The sample ranges of a minibatch of `samples` cut into `parts`.
pub(super) fn part_ranges(samples: usize, parts: usize) -> Vec<std::ops::Range<usize>> {
    (0..parts)
        .map(|i| i * samples / parts..(i + 1) * samples / parts)
        .collect()
}

/// Fewest samples in one part of a sharded update.
pub const MIN_PART: usize = 64;

/// Parts of a sharded update on the CPU.
pub const MAX_PARTS: usize = 2;

/// The learner's rayon pool: one thread per part, at most as many as rayon's global pool has
/// (`run.threads`), built once.
pub(super) fn part_pool() -> &'static rayon::ThreadPool {
    static POOL: std::sync::OnceLock<rayon::ThreadPool> = std::sync::OnceLock::new();
    POOL.get_or_init(|| {
        crate::keep_freed_memory();
        rayon::ThreadPoolBuilder::new()
            .num_threads(MAX_PARTS.min(rayon::current_num_threads()))
            .thread_name(|i| format!("psac-learner-{i}"))
            .build()
            .expect("threads for the learner")
    })
}

/// The minibatch and its noise cut into `parts` consecutive ranges of samples (views).
pub(super) fn shard(b: &Batch, noise: &Noise, parts: usize) -> Vec<(Batch, Noise)> {
    let samples = b.obs.dims()[1];
    part_ranges(samples, parts)
        .into_iter()
        .map(|r| {
            let (lo, hi) = (r.start, r.end);
            let cut = |t: &Tensor<3>| t.clone().narrow(1, lo, hi - lo);
            let n = Noise {
                next: cut(&noise.next),
                current: cut(&noise.current),
            };
            (b.map(cut), n)
        })
        .collect()
}

/// `f` on every part (one or two), results in the parts' order. Two parts run as one
/// `rayon::join` on the learner's two-thread pool. Each thread works on its own part, and
/// the work that the ops inside split (gemm's column blocks above its size threshold, flex's
/// chunks) stays with its thread while the other is busy. When one part finishes first, its
/// thread takes the rest of that work from the other, so the slower half does not set the
/// phase on a noisy machine (a pool per part is slower: `docs/performance.md`). Which
/// thread computes an element does not change its arithmetic (tested: two copies of a
/// learner stay the same bits).
pub(super) fn over<P: Sync, T: Send>(parts: &[P], f: impl Fn(&P) -> T + Sync) -> Vec<T> {
    match parts {
        [one] => vec![f(one)],
        [first, second] => {
            let (a, b) = part_pool().install(|| rayon::join(|| f(first), || f(second)));
            vec![a, b]
        }
        _ => unreachable!("at most {MAX_PARTS} parts"),
    }
}

/// One Adam step of `params` on the sum of the parts' gradients (`grads[part][param]`).
/// With several parts, the parameters are split into as many groups of about equal size
/// that move in parallel (each parameter's step is element-wise and its own). Each
/// parameter's tensors are moved into its group, so that the step can write them in place.
pub(super) fn adam_step(
    opt: &mut Adam,
    params: Vec<Tensor<3>>,
    grads: Vec<Vec<Tensor<3>>>,
) -> Vec<Tensor<3>> {
    opt.begin_step();
    let sizes: Vec<usize> = params.iter().map(|p| p.shape().num_elements()).collect();
    let groups = balanced_groups(&sizes, grads.len());
    // Per parameter: (θ, the parts' gradients, m, v).
    let mut shares: Vec<Vec<Tensor<3>>> = (0..params.len()).map(|_| Vec::new()).collect();
    for part in grads {
        for (i, g) in part.into_iter().enumerate() {
            shares[i].push(g);
        }
    }
    let mut slots: Vec<Option<_>> = params
        .into_iter()
        .zip(shares)
        .zip(opt.take_moments())
        .map(|((p, g), (m, v))| Some((p, g, m, v)))
        .collect();
    let groups: Vec<std::sync::Mutex<Vec<_>>> = groups
        .into_iter()
        .map(|group| {
            let mine: Vec<_> = group
                .into_iter()
                .map(|i| (i, slots[i].take().expect("each parameter in one group")))
                .collect();
            std::sync::Mutex::new(mine)
        })
        .collect();
    let opt_ref = &*opt;
    let moved = over(&groups, |group| {
        let mine = std::mem::take(&mut *group.lock().expect("a group moves once"));
        mine.into_iter()
            .map(|(i, (p, g, m, v))| (i, opt_ref.moved(p, g, m, v)))
            .collect::<Vec<_>>()
    });
    let mut moved: Vec<_> = moved.into_iter().flatten().collect();
    moved.sort_by_key(|(i, _)| *i);
    opt.finish_step(moved.into_iter().map(|(_, m)| m).collect())
}

/// The parts' shares summed, in the parts' order.
pub(super) fn sum_parts(shares: impl IntoIterator<Item = Tensor<3>>) -> Tensor<3> {
    shares
        .into_iter()
        .reduce(|a, b| a + b)
        .expect("an update has at least one part")
}

/// Indices `0..sizes.len()` in `n` groups of about equal total size (largest first, each to
/// the lightest group), each group in increasing order.
pub(super) fn balanced_groups(sizes: &[usize], n: usize) -> Vec<Vec<usize>> {
    let mut order: Vec<usize> = (0..sizes.len()).collect();
    order.sort_by_key(|&i| std::cmp::Reverse(sizes[i]));
    let mut groups = vec![(0usize, Vec::new()); n.max(1)];
    for i in order {
        let lightest = groups
            .iter_mut()
            .min_by_key(|(total, _)| *total)
            .expect("one group");
        lightest.0 += sizes[i];
        lightest.1.push(i);
    }
    groups
        .into_iter()
        .map(|(_, mut g)| {
            g.sort_unstable();
            g
        })
        .collect()
}
