//! The replay buffer: a ring of tensors on the learner's device, one region per member
//! (`[K, C, ·]`), filled from the environment's output tensors and sampled with indices drawn
//! on the device. Rows `[0, protected)` are never overwritten (P-SAC keeps its dataset D₁
//! there); the ring cycles through `[protected, C)`.
//!
//! On a device each column tensor is one storage binding, which adapters cap (about 2 GiB on
//! NVIDIA, 128 MiB on lavapipe). [`Replay::within_binding`] therefore keeps the members in
//! parts, each part's columns `[k_p, C, ·]` within the cap; a run is refused only when one
//! member's column alone exceeds it. Sampling draws the indices of all members at once, so
//! the parts change where rows live, never which rows are drawn.

use super::{Batch, ACT};
use burn::tensor::{Device, Distribution, Int, Tensor};
use std::ops::Range;

/// Transitions of one vector step (or a dataset), `[K, n, ·]`.
pub type Transitions = Batch;

/// The widths of the columns for observations of `obs_width` values, in the order of
/// [`Replay::rows_to_host`] and [`Replay::fill_from_host`]: s, a, r, s', terminated.
pub fn column_widths(obs_width: usize) -> [usize; 5] {
    [obs_width, ACT, 1, obs_width, 1]
}

/// Members `first..first + k` of the buffer, their columns `[k, C, ·]`.
#[derive(Debug, Clone)]
struct Part {
    first: usize,
    k: usize,
    data: Batch,
}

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
    /// Values per observation.
    pub obs_width: usize,
    /// The protected rows' Monte-Carlo return-to-go `[K, protected, 1]` (P-SAC's D1), when
    /// known: the critics' floor on those rows.
    pub demo_return: Option<Tensor<3>>,
    parts: Vec<Part>,
    max_binding: Option<u64>,
    device: Device,
    scratch: Tensor<3>,
}

/// Bytes of one member's widest column (the observations, `obs_width` values each) at
/// `capacity` rows.
pub fn member_column_bytes(capacity: usize, obs_width: usize) -> u64 {
    (capacity as u64).saturating_mul((obs_width * 4) as u64)
}

/// The members of each part when no column may exceed `max_binding` bytes: as many members
/// per part as fit. Refused (with the sizes) when one member's column alone does not fit.
pub fn member_parts(
    k: usize,
    capacity: usize,
    obs_width: usize,
    max_binding: u64,
) -> Result<Vec<Range<usize>>, String> {
    let one = member_column_bytes(capacity, obs_width);
    if one > max_binding {
        return Err(format!(
            "one member's replay observation column needs {} ({capacity} rows × {obs_width} floats), \
             more than one storage binding holds ({})",
            crate::config::format_bytes(one),
            crate::config::format_bytes(max_binding)
        ));
    }
    let per = ((max_binding / one.max(1)) as usize).clamp(1, k.max(1));
    Ok((0..k).step_by(per).map(|f| f..(f + per).min(k)).collect())
}

fn columns(k: usize, capacity: usize, obs_width: usize, device: &Device) -> Batch {
    let z = |d: usize| Tensor::zeros([k, capacity, d], device);
    Batch {
        obs: z(obs_width),
        action: z(ACT),
        reward: z(1),
        next_obs: z(obs_width),
        terminated: z(1),
    }
}

impl Replay {
    /// An empty ring of `capacity` rows per member of observations of `obs_width` values,
    /// each column one tensor.
    pub fn new(k: usize, capacity: usize, obs_width: usize, device: &Device) -> Replay {
        Replay::from_parts(
            k,
            capacity,
            obs_width,
            device,
            std::iter::once(0..k).collect(),
            None,
        )
    }

    /// An empty ring whose column tensors each stay within `max_binding` bytes (members in
    /// parts, [`member_parts`]); refused when one member's column alone exceeds it.
    pub fn within_binding(
        k: usize,
        capacity: usize,
        obs_width: usize,
        device: &Device,
        max_binding: u64,
    ) -> Result<Replay, String> {
        let parts = member_parts(k, capacity, obs_width, max_binding)?;
        Ok(Replay::from_parts(
            k,
            capacity,
            obs_width,
            device,
            parts,
            Some(max_binding),
        ))
    }

    fn from_parts(
        k: usize,
        capacity: usize,
        obs_width: usize,
        device: &Device,
        parts: Vec<Range<usize>>,
        max_binding: Option<u64>,
    ) -> Replay {
        Replay {
            k,
            capacity,
            protected: 0,
            pos: 0,
            len: 0,
            obs_width,
            demo_return: None,
            parts: parts
                .into_iter()
                .map(|r| Part {
                    first: r.start,
                    k: r.len(),
                    data: columns(r.len(), capacity, obs_width, device),
                })
                .collect(),
            max_binding,
            device: device.clone(),
            scratch: Tensor::zeros([1, 1, 1], device),
        }
    }

    /// An empty ring like this one (the same members and binding cap) of `capacity` rows.
    pub fn emptied(&self, capacity: usize) -> Result<Replay, String> {
        match self.max_binding {
            Some(b) => Replay::within_binding(self.k, capacity, self.obs_width, &self.device, b),
            None => Ok(Replay::new(self.k, capacity, self.obs_width, &self.device)),
        }
    }

    /// How many parts the members are kept in (1 unless a binding cap splits them).
    pub fn parts(&self) -> usize {
        self.parts.len()
    }

    /// Rows `rows` of members `members`, `[|members|, |rows|, ·]` (a copy when they span
    /// parts).
    pub fn rows(&self, members: Range<usize>, rows: Range<usize>) -> Batch {
        let mut pieces: Vec<Batch> = Vec::new();
        for p in &self.parts {
            let lo = members.start.max(p.first);
            let hi = members.end.min(p.first + p.k);
            if lo >= hi {
                continue;
            }
            let rows = rows.clone();
            pieces.push(p.data.map(|t| {
                let d = t.dims()[2];
                t.clone()
                    .slice([lo - p.first..hi - p.first, rows.clone(), 0..d])
            }));
        }
        cat_members(pieces)
    }

    /// Every row of every member, `[K, C, ·]`.
    pub fn data(&self) -> Batch {
        self.rows(0..self.k, 0..self.capacity)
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
        let one = |t: &Tensor<3>, at: usize| t.clone().narrow(0, at, 1);
        let p = self
            .parts
            .iter()
            .find(|p| (p.first..p.first + p.k).contains(&m))
            .expect("a member of the buffer");
        Replay {
            k: 1,
            capacity: self.capacity,
            protected: self.protected,
            pos: self.pos,
            len: self.len,
            obs_width: self.obs_width,
            demo_return: self.demo_return.as_ref().map(|t| one(t, m)),
            parts: vec![Part {
                first: 0,
                k: 1,
                data: p.data.map(|t| one(t, m - p.first)),
            }],
            max_binding: self.max_binding,
            device: self.device.clone(),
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
        let scratch = self.scratch.clone();
        for p in &mut self.parts {
            let members = p.first..p.first + p.k;
            put_rows(p, at, t, members, rows.clone(), &scratch);
        }
    }

    /// Rows `0..n` of every member from host columns, each `[K, n, ·]` row-major (s, a, r,
    /// s', terminated), uploaded part by part (no tensor larger than a part's). The ring's
    /// position and fill are the caller's to set.
    pub fn fill_from_host(&mut self, columns: [&[f32]; 5], n: usize) {
        let widths = column_widths(self.obs_width);
        for (c, w) in columns.iter().zip(widths) {
            assert_eq!(
                c.len(),
                self.k * n * w,
                "a column of {n} rows × {w} for {} members",
                self.k
            );
        }
        let scratch = self.scratch.clone();
        let device = self.device.clone();
        for p in &mut self.parts {
            let col = |c: usize| {
                let w = widths[c];
                let v = columns[c][p.first * n * w..(p.first + p.k) * n * w].to_vec();
                Tensor::from_data(burn::tensor::TensorData::new(v, [p.k, n, w]), &device)
            };
            let b = Batch {
                obs: col(0),
                action: col(1),
                reward: col(2),
                next_obs: col(3),
                terminated: col(4),
            };
            put_rows(p, 0, &b, 0..p.k, 0..n, &scratch);
        }
    }

    /// Rows `0..n` of every member read back to the host, each column `[K, n, ·]` row-major
    /// (s, a, r, s', terminated), part by part.
    pub fn rows_to_host(&self, n: usize) -> [Vec<f32>; 5] {
        let mut out: [Vec<f32>; 5] = Default::default();
        for p in &self.parts {
            let cols = [
                &p.data.obs,
                &p.data.action,
                &p.data.reward,
                &p.data.next_obs,
                &p.data.terminated,
            ];
            for (o, t) in out.iter_mut().zip(cols) {
                let d = t.dims()[2];
                let v: Vec<f32> = t
                    .clone()
                    .slice([0..p.k, 0..n, 0..d])
                    .into_data()
                    .try_into_vec()
                    .expect("float32 replay");
                o.extend(v);
            }
        }
        out
    }

    /// Uniform indices into the filled rows, `[K, B]`, drawn on the device.
    pub fn sample_indices(&self, batch: usize) -> Tensor<2, Int> {
        assert!(self.len > 0, "sampling an empty replay buffer");
        let device = &self.device;
        let u: Tensor<2> = super::draw::random([self.k, batch], Distribution::Default, device);
        u.mul_scalar(self.len as f64)
            .floor()
            .clamp_max((self.len - 1) as f64)
            .int()
    }

    /// The rows `idx: [K, B]` of each member's region.
    pub fn gather(&self, idx: Tensor<2, Int>) -> Batch {
        let [_, b] = idx.dims();
        let device = idx.device();
        let pieces = self
            .parts
            .iter()
            .map(|p| {
                let k = p.k;
                let idx = idx.clone().narrow(0, p.first, k);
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
                p.data.map(take)
            })
            .collect();
        cat_members(pieces)
    }

    /// A uniform minibatch of `batch` rows per member.
    pub fn sample(&self, batch: usize) -> Batch {
        self.gather(self.sample_indices(batch))
    }

    /// Uniform indices into rows `[lo, hi)`, `[K, n]`, drawn on the device.
    fn indices_in(&self, n: usize, lo: usize, hi: usize) -> Tensor<2, Int> {
        assert!(hi > lo, "sampling an empty range of the replay buffer");
        let device = &self.device;
        let u: Tensor<2> = super::draw::random([self.k, n], Distribution::Default, device);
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

/// Writes rows `rows` of members `members` of `t` at row `at` of part `p`.
fn put_rows(
    p: &mut Part,
    at: usize,
    t: &Transitions,
    members: Range<usize>,
    rows: Range<usize>,
    scratch: &Tensor<3>,
) {
    let (k, n) = (p.k, rows.len());
    // The ring is moved out, written and moved back: held once, it is written in place (a
    // second holder would make burn copy the whole column).
    let put = |dst: &mut Tensor<3>, src: &Tensor<3>| {
        let d = src.dims()[2];
        let part = src.clone().slice([members.clone(), rows.clone(), 0..d]);
        let ring = std::mem::replace(dst, scratch.clone());
        *dst = ring.slice_assign([0..k, at..at + n, 0..d], part);
    };
    put(&mut p.data.obs, &t.obs);
    put(&mut p.data.action, &t.action);
    put(&mut p.data.reward, &t.reward);
    put(&mut p.data.next_obs, &t.next_obs);
    put(&mut p.data.terminated, &t.terminated);
}

/// Batches of consecutive members, joined along the member axis (no copy for one).
fn cat_members(mut pieces: Vec<Batch>) -> Batch {
    if pieces.len() == 1 {
        return pieces.pop().expect("one piece");
    }
    let cat =
        |f: fn(&Batch) -> &Tensor<3>| Tensor::cat(pieces.iter().map(|b| f(b).clone()).collect(), 0);
    Batch {
        obs: cat(|b| &b.obs),
        action: cat(|b| &b.action),
        reward: cat(|b| &b.reward),
        next_obs: cat(|b| &b.next_obs),
        terminated: cat(|b| &b.terminated),
    }
}
