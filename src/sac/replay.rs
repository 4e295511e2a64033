//! The replay buffer: a ring of tensors on the learner's device, one region per member
//! (`[K, C, ·]`), filled from the environment's output tensors and sampled with indices drawn
//! on the device. Rows `[0, protected)` are never overwritten (P-SAC keeps its dataset D₁
//! there); the ring cycles through `[protected, C)`.

use super::{Batch, ACT};
use crate::env::OBS;
use burn::tensor::{Device, Distribution, Int, Tensor};

/// Transitions of one vector step (or a dataset), `[K, n, ·]`.
pub type Transitions = Batch;

/// A ring of transitions per member.
#[derive(Debug, Clone)]
pub struct Replay {
    /// Members.
    pub k: usize,
    /// Rows per member.
    pub capacity: usize,
    /// Rows kept forever at the front.
    pub protected: usize,
    /// Next row written.
    pub pos: usize,
    /// Rows filled.
    pub len: usize,
    /// The columns: s, a, r, s', terminated.
    pub data: Batch,
    /// The protected rows' Monte-Carlo return-to-go `[K, protected, 1]` (P-SAC's D1), when
    /// known: the critics' floor on those rows.
    pub demo_return: Option<Tensor<3>>,
    scratch: Tensor<3>,
}

impl Replay {
    /// An empty ring of `capacity` rows per member.
    pub fn new(k: usize, capacity: usize, device: &Device) -> Replay {
        let z = |d: usize| Tensor::zeros([k, capacity, d], device);
        Replay {
            k,
            capacity,
            protected: 0,
            pos: 0,
            len: 0,
            data: Batch {
                obs: z(OBS),
                action: z(ACT),
                reward: z(1),
                next_obs: z(OBS),
                terminated: z(1),
            },
            demo_return: None,
            scratch: Tensor::zeros([1, 1, 1], device),
        }
    }

    /// Appends `[K, n, ·]` rows, overwriting the oldest unprotected ones when full.
    pub fn insert(&mut self, t: &Transitions) {
        let n = t.obs.dims()[1];
        let ring = self.capacity - self.protected;
        assert!(
            n <= ring,
            "{n} transitions do not fit a ring of {ring} rows"
        );
        let first = n.min(self.capacity - self.pos);
        self.write(self.pos, t, 0..first);
        if first < n {
            self.write(self.protected, t, first..n);
        }
        self.pos += n;
        if self.pos >= self.capacity {
            self.pos -= ring;
        }
        self.len = (self.len + n).min(self.capacity);
    }

    /// Member `m`'s region alone, as a one-member ring (same rows, same position).
    pub fn select(&self, m: usize) -> Replay {
        let one = |t: &Tensor<3>| t.clone().narrow(0, m, 1);
        Replay {
            k: 1,
            capacity: self.capacity,
            protected: self.protected,
            pos: self.pos,
            len: self.len,
            data: self.data.map(one),
            demo_return: self.demo_return.as_ref().map(one),
            scratch: self.scratch.clone(),
        }
    }

    /// Marks everything inserted so far as protected (never overwritten).
    pub fn protect_current(&mut self) {
        assert!(
            self.len < self.capacity,
            "the buffer must have room beyond its protected rows"
        );
        self.protected = self.len;
        self.pos = self.len;
    }

    fn write(&mut self, at: usize, t: &Transitions, rows: std::ops::Range<usize>) {
        let k = self.k;
        let n = rows.len();
        let scratch = self.scratch.clone();
        // The ring is moved out, written and moved back: held once, it is written in place
        // (a second holder would make burn copy the whole column).
        let put = |dst: &mut Tensor<3>, src: &Tensor<3>| {
            let d = src.dims()[2];
            let part = src.clone().slice([0..k, rows.clone(), 0..d]);
            let ring = std::mem::replace(dst, scratch.clone());
            *dst = ring.slice_assign([0..k, at..at + n, 0..d], part);
        };
        put(&mut self.data.obs, &t.obs);
        put(&mut self.data.action, &t.action);
        put(&mut self.data.reward, &t.reward);
        put(&mut self.data.next_obs, &t.next_obs);
        put(&mut self.data.terminated, &t.terminated);
    }

    /// Uniform indices into the filled rows, `[K, B]`, drawn on the device.
    pub fn sample_indices(&self, batch: usize) -> Tensor<2, Int> {
        assert!(self.len > 0, "sampling an empty replay buffer");
        let device = self.data.obs.device();
        let u: Tensor<2> = Tensor::random([self.k, batch], Distribution::Default, &device);
        u.mul_scalar(self.len as f64)
            .floor()
            .clamp_max((self.len - 1) as f64)
            .int()
    }

    /// The rows `idx: [K, B]` of each member's region.
    pub fn gather(&self, idx: Tensor<2, Int>) -> Batch {
        let [k, b] = idx.dims();
        let device = idx.device();
        let offsets: Tensor<2, Int> = Tensor::<1, Int>::arange(0..k as i64, &device)
            .reshape([k, 1])
            .mul_scalar(self.capacity as i64);
        let flat = (idx + offsets).reshape([k * b]);
        let take = |src: &Tensor<3>| {
            let d = src.dims()[2];
            src.clone()
                .reshape([k * self.capacity, d])
                .select(0, flat.clone())
                .reshape([k, b, d])
        };
        self.data.map(take)
    }

    /// A uniform minibatch of `batch` rows per member.
    pub fn sample(&self, batch: usize) -> Batch {
        self.gather(self.sample_indices(batch))
    }

    /// Uniform indices into rows `[lo, hi)`, `[K, n]`, drawn on the device.
    fn indices_in(&self, n: usize, lo: usize, hi: usize) -> Tensor<2, Int> {
        assert!(hi > lo, "sampling an empty range of the replay buffer");
        let device = self.data.obs.device();
        let u: Tensor<2> = Tensor::random([self.k, n], Distribution::Default, &device);
        u.mul_scalar((hi - lo) as f64)
            .floor()
            .clamp_max((hi - lo - 1) as f64)
            .add_scalar(lo as f64)
            .int()
    }

    /// A minibatch of `batch` rows per member whose first `demos` rows come from the protected
    /// rows (D1) and the rest from the others (RLPD's symmetric sampling; all rows while
    /// nothing else is there). With `demos = 0` it is [`Replay::sample`], draw for draw.
    /// Returns the batch and, when known, its D1 rows' return-to-go `[K, demos, 1]`.
    pub fn sample_with_demos(&self, batch: usize, demos: usize) -> (Batch, Option<Tensor<3>>) {
        if demos == 0 {
            return (self.sample(batch), None);
        }
        assert!(demos <= batch, "{demos} D1 rows in a minibatch of {batch}");
        assert!(
            self.protected > 0,
            "D1 rows asked for, but no row is protected"
        );
        let d = self.indices_in(demos, 0, self.protected);
        let rest = batch - demos;
        let idx = if rest == 0 {
            d.clone()
        } else {
            let lo = if self.len > self.protected {
                self.protected
            } else {
                0
            };
            Tensor::cat(vec![d.clone(), self.indices_in(rest, lo, self.len)], 1)
        };
        let floor = self.demo_return.as_ref().map(|r| {
            let k = self.k;
            let p = self.protected;
            let offsets: Tensor<2, Int> = Tensor::<1, Int>::arange(0..k as i64, &d.device())
                .reshape([k, 1])
                .mul_scalar(p as i64);
            let flat = (d + offsets).reshape([k * demos]);
            r.clone()
                .reshape([k * p, 1])
                .select(0, flat)
                .reshape([k, demos, 1])
        });
        (self.gather(idx), floor)
    }
}
