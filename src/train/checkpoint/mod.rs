//! Checkpoints: one file, `DIR/checkpoint.bin`, written to a fresh temporary beside it and renamed,
//! so a run killed at any instant leaves the previous checkpoint or the new one, never half
//! of one. Layout (format 2): the magic line, three little-endian fields — u64 header length,
//! u64 payload length, u32 CRC-32C of header and payload — then the JSON header (counters,
//! environment state, replay ring positions, optimiser step counts, the run's resolved config,
//! and the name, shape and offset of every tensor), then the tensors' float32 values,
//! little-endian.
//!
//! A checkpoint verifies itself before anything is restored: the lengths are checked against
//! the file's size before any allocation, the checksum against header and payload, every
//! tensor's extent against the payload and its shape against the config, and every value must
//! be finite. A failed check is a named [`CheckpointError::Invalid`]; the file is not touched.

mod read;

use crate::env::EnvState;
use crate::sac::adam::Adam;
use crate::sac::net::Mlp;
use crate::sac::replay::{column_widths, Replay};
use crate::sac::Sac;
use burn::tensor::{Device, Tensor, TensorData};
pub use read::saved_config;
use read::{read_verified, Verified};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

const MAGIC: &[u8] = b"PSAC-CHECKPOINT-2\n";
/// The format written before checksums (refused with a clear message).
const MAGIC_1: &[u8] = b"PSAC-CHECKPOINT-1\n";
/// Header length, payload length, CRC.
const FIXED: usize = 8 + 8 + 4;

/// Why a checkpoint could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// Filesystem trouble.
    #[error("checkpoint {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// Not a checkpoint, or one of another shape.
    #[error("checkpoint {path}: {message}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

/// Training progress.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Counters {
    /// Epochs finished.
    pub epoch: u64,
    /// Env steps over all instances.
    pub env_steps: u64,
    /// Vector steps.
    pub vector_steps: u64,
    /// Gradient steps.
    pub updates: u64,
    /// Episodes ended.
    pub episodes: u64,
    /// Wall time so far (s), over all sessions of the run.
    pub wall_s: f64,
}

/// Why a member of a batched run was stopped (its loss went non-finite); the others go on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Stopped {
    /// The statistic that became non-finite.
    pub quantity: String,
    /// The first gradient step at which it was.
    pub update: u64,
    /// The epoch (1-based, as in the metrics) at whose end it was stopped.
    pub epoch: u64,
}

#[derive(Debug, Serialize, Deserialize)]
struct TensorEntry {
    shape: Vec<usize>,
    offset: u64,
    len: u64,
}

#[derive(Debug, Serialize, Deserialize)]
struct Header {
    counters: Counters,
    env: EnvState,
    members: usize,
    replay_capacity: usize,
    replay_protected: usize,
    replay_pos: usize,
    replay_len: usize,
    sac_updates: u64,
    adam_steps: [u64; 3],
    /// Per member: `Some` once it was stopped.
    #[serde(default)]
    stopped: Vec<Option<Stopped>>,
    /// The resolved config the run had when this checkpoint was written (TOML).
    #[serde(default)]
    config: String,
    tensors: BTreeMap<String, TensorEntry>,
}

/// What a checkpoint restores.
pub struct Restored {
    /// Counters.
    pub counters: Counters,
    /// The environment's episodes in flight.
    pub env: EnvState,
    /// Per member: `Some` when it was stopped (empty in checkpoints written before batching).
    pub stopped: Vec<Option<Stopped>>,
    /// The replay ring's capacity now (it may have grown for an extended budget).
    pub replay_capacity: usize,
    /// Its capacity in the checkpoint.
    pub saved_replay_capacity: usize,
}

fn named_nets(sac: &Sac) -> Vec<(String, Tensor<3>)> {
    let mut out = Vec::new();
    let mut add = |prefix: &str, ts: Vec<Tensor<3>>| {
        for (i, t) in ts.into_iter().enumerate() {
            out.push((format!("{prefix}.{i}"), t));
        }
    };
    add("actor", sac.actor.params());
    add("critic", sac.critic.params());
    add("critic_target", sac.critic_target.params());
    add("log_alpha", vec![sac.log_alpha.clone()]);
    for (name, opt) in [
        ("actor_opt", &sac.actor_opt),
        ("critic_opt", &sac.critic_opt),
        ("alpha_opt", &sac.alpha_opt),
    ] {
        add(&format!("{name}.m"), opt.m.clone());
        add(&format!("{name}.v"), opt.v.clone());
    }
    out
}

/// The replay columns' names in the checkpoint, in the order of [`column_widths`].
const REPLAY_COLUMNS: [&str; 5] = [
    "replay.obs",
    "replay.action",
    "replay.reward",
    "replay.next_obs",
    "replay.terminated",
];

/// Writes the checkpoint atomically (a host read-back of every tensor: a deliberate act).
pub fn save(
    path: &Path,
    sac: &Sac,
    replay: &Replay,
    counters: &Counters,
    env: &EnvState,
    stopped: &[Option<Stopped>],
    config: &str,
) -> Result<(), CheckpointError> {
    let io = |source| CheckpointError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut tensors = BTreeMap::new();
    let mut blobs: Vec<Vec<f32>> = Vec::new();
    let mut offset = 0u64;
    let mut push_values = |name: String,
                           shape: Vec<usize>,
                           v: Vec<f32>,
                           tensors: &mut BTreeMap<String, TensorEntry>| {
        tensors.insert(
            name,
            TensorEntry {
                shape,
                offset,
                len: v.len() as u64,
            },
        );
        offset += v.len() as u64;
        blobs.push(v);
    };
    let values = |t: Tensor<3>| -> (Vec<usize>, Vec<f32>) {
        let shape = t.dims().to_vec();
        (shape, t.into_data().try_into_vec().expect("float32 tensor"))
    };
    for (name, t) in named_nets(sac) {
        let (shape, v) = values(t);
        push_values(name, shape, v, &mut tensors);
    }
    // Only the filled rows of the replay ring, read back part by part.
    let (k, n) = (replay.k, replay.len);
    let columns = REPLAY_COLUMNS.iter().zip(column_widths(replay.obs_width));
    for ((name, width), v) in columns.zip(replay.rows_to_host(n)) {
        push_values(name.to_string(), vec![k, n, width], v, &mut tensors);
    }
    if let Some(r) = &replay.demo_return {
        let (shape, v) = values(r.clone());
        push_values("replay.demo_return".into(), shape, v, &mut tensors);
    }
    let header = Header {
        counters: *counters,
        env: env.clone(),
        members: sac.k,
        replay_capacity: replay.capacity,
        replay_protected: replay.protected,
        replay_pos: replay.pos,
        replay_len: replay.len,
        sac_updates: sac.updates,
        adam_steps: [sac.actor_opt.t, sac.critic_opt.t, sac.alpha_opt.t],
        stopped: stopped.to_vec(),
        config: config.to_string(),
        tensors,
    };
    let json = serde_json::to_vec(&header).expect("plain data");
    let mut crc = crc32c::crc32c(&json);
    for b in &blobs {
        crc = crc32c::crc32c_append(crc, bytemuck::cast_slice(b));
    }
    // Through a fresh temporary beside it (never a planted link), synced, then renamed.
    crate::files::write_with(path, |w| {
        w.write_all(MAGIC)?;
        w.write_all(&(json.len() as u64).to_le_bytes())?;
        w.write_all(&(offset * 4).to_le_bytes())?;
        w.write_all(&crc.to_le_bytes())?;
        w.write_all(&json)?;
        for b in &blobs {
            w.write_all(bytemuck::cast_slice(b))?;
        }
        Ok(())
    })
    .map_err(io)?;
    if let Some(dir) = path.parent() {
        if let Ok(d) = std::fs::File::open(dir) {
            let _ = d.sync_all();
        }
    }
    Ok(())
}

/// What a resumed run needs of its replay ring: room for the rest of its budget.
#[derive(Debug, Clone, Copy)]
pub struct Grow {
    /// The budget now (`run.env_steps`, perhaps extended).
    pub env_steps: u64,
    /// `sac.buffer_size` now.
    pub buffer_size: usize,
    /// `env.num_envs`.
    pub num_envs: usize,
}

/// A verified checkpoint's tensors, looked up by name and shape, with refusals that name the
/// file.
struct Saved<'a> {
    path: &'a Path,
    h: &'a Header,
    values: &'a [f32],
}

impl Saved<'_> {
    fn invalid(&self, message: String) -> CheckpointError {
        CheckpointError::Invalid {
            path: self.path.to_path_buf(),
            message,
        }
    }

    /// The values of tensor `name`, whose shape must be `expect`.
    fn values(&self, name: &str, expect: &[usize]) -> Result<&[f32], CheckpointError> {
        let e = self
            .h
            .tensors
            .get(name)
            .ok_or_else(|| self.invalid(format!("tensor {name} missing")))?;
        if e.shape != expect {
            return Err(self.invalid(format!(
                "tensor {name} has shape {:?}, the config needs {expect:?}",
                e.shape
            )));
        }
        // Extents were checked against the payload by read_verified.
        Ok(&self.values[e.offset as usize..(e.offset + e.len) as usize])
    }

    fn tensor(
        &self,
        name: &str,
        expect: &[usize],
        device: &Device,
    ) -> Result<Tensor<3>, CheckpointError> {
        let v = self.values(name, expect)?.to_vec();
        Ok(Tensor::from_data(
            TensorData::new(v, [expect[0], expect[1], expect[2]]),
            device,
        ))
    }

    /// Tensors `prefix.0`, `prefix.1`, ... shaped like `like`.
    fn restore(
        &self,
        prefix: &str,
        like: Vec<Tensor<3>>,
        device: &Device,
    ) -> Result<Vec<Tensor<3>>, CheckpointError> {
        like.iter()
            .enumerate()
            .map(|(i, t)| self.tensor(&format!("{prefix}.{i}"), &t.dims(), device))
            .collect()
    }

    /// The networks, the temperature and the optimisers' moments and steps into `sac`.
    fn learner(&self, sac: &mut Sac, device: &Device) -> Result<(), CheckpointError> {
        let h = self.h;
        sac.actor = Mlp::from_params(self.restore("actor", sac.actor.params(), device)?);
        sac.critic = Mlp::from_params(self.restore("critic", sac.critic.params(), device)?);
        sac.critic_target =
            Mlp::from_params(self.restore("critic_target", sac.critic_target.params(), device)?);
        sac.log_alpha = self.tensor("log_alpha.0", &sac.log_alpha.dims(), device)?;
        let opt = |name: &str, o: &mut Adam, t: u64| -> Result<(), CheckpointError> {
            o.m = self.restore(&format!("{name}.m"), o.m.clone(), device)?;
            o.v = self.restore(&format!("{name}.v"), o.v.clone(), device)?;
            o.t = t;
            Ok(())
        };
        opt("actor_opt", &mut sac.actor_opt, h.adam_steps[0])?;
        opt("critic_opt", &mut sac.critic_opt, h.adam_steps[1])?;
        opt("alpha_opt", &mut sac.alpha_opt, h.adam_steps[2])?;
        sac.updates = h.sac_updates;
        Ok(())
    }

    /// The replay ring's capacity on resume: the saved one, grown with `grow` to hold the
    /// rest of the budget when the ring has not wrapped; a smaller `sac.buffer_size` refused.
    fn capacity(&self, grow: Option<Grow>) -> Result<usize, CheckpointError> {
        let h = self.h;
        let mut capacity = h.replay_capacity;
        if let Some(g) = grow {
            if g.buffer_size < h.replay_capacity {
                return Err(self.invalid(format!(
                    "sac.buffer_size = {}: the run's replay ring has {} rows of capacity ({} \
                     filled); it cannot shrink on resume: use at least {}",
                    g.buffer_size, h.replay_capacity, h.replay_len, h.replay_capacity
                )));
            }
            // An extended budget: room for the rest of it, when the ring has not wrapped.
            let rest = g.env_steps.saturating_sub(h.counters.env_steps) as usize;
            let wanted = g.buffer_size.min(h.replay_len + rest + g.num_envs);
            if wanted > capacity && h.replay_len < h.replay_capacity {
                capacity = wanted;
            }
        }
        Ok(capacity)
    }

    /// The replay ring's rows and positions into `replay`, rebuilt with `capacity` rows.
    fn replay(
        &self,
        replay: &mut Replay,
        capacity: usize,
        device: &Device,
    ) -> Result<(), CheckpointError> {
        let h = self.h;
        let k = replay.k;
        let columns = REPLAY_COLUMNS
            .into_iter()
            .zip(column_widths(replay.obs_width))
            .map(|(name, width)| self.values(name, &[k, h.replay_len, width]))
            .collect::<Result<Vec<&[f32]>, _>>()?;
        *replay = replay.emptied(capacity).map_err(|m| {
            self.invalid(format!(
                "the replay ring of {capacity} rows does not fit this device: {m}"
            ))
        })?;
        if h.replay_len > 0 {
            let c: [&[f32]; 5] = columns.try_into().expect("five columns");
            replay.fill_from_host(c, h.replay_len);
        }
        replay.protected = h.replay_protected;
        replay.pos = h.replay_pos;
        replay.len = h.replay_len;
        replay.demo_return = match h.tensors.contains_key("replay.demo_return") {
            true => Some(self.tensor("replay.demo_return", &[k, h.replay_protected, 1], device)?),
            false => None,
        };
        Ok(())
    }
}

/// Loads a checkpoint into `sac` and `replay` (built with the run's config on `device`),
/// after verifying it. With `grow`, the ring keeps its saved rows and grows to hold the rest
/// of the budget (up to `sac.buffer_size`) when it has not wrapped; a `sac.buffer_size` below
/// the saved capacity is refused.
pub fn load(
    path: &Path,
    sac: &mut Sac,
    replay: Option<&mut Replay>,
    grow: Option<Grow>,
    device: &Device,
) -> Result<Restored, CheckpointError> {
    let Verified { header: h, values } = read_verified(path)?;
    let saved = Saved {
        path,
        h: &h,
        values: &values,
    };
    if h.members != sac.k {
        return Err(saved.invalid(format!(
            "it holds {} member(s); the config asks for {}",
            h.members, sac.k
        )));
    }
    saved.learner(sac, device)?;
    let capacity = match replay {
        None => h.replay_capacity,
        Some(replay) => {
            let capacity = saved.capacity(grow)?;
            saved.replay(replay, capacity, device)?;
            capacity
        }
    };
    Ok(Restored {
        counters: h.counters,
        env: h.env,
        stopped: h.stopped,
        replay_capacity: capacity,
        saved_replay_capacity: h.replay_capacity,
    })
}
