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

use crate::env::EnvState;
use crate::sac::adam::Adam;
use crate::sac::net::Mlp;
use crate::sac::replay::{column_widths, Replay};
use crate::sac::Sac;
use burn::tensor::{Device, Tensor, TensorData};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::{Read, Write};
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

/// The largest counter a checkpoint may hold: 2⁵³ (exact in float64; far beyond any run), so
/// that nothing restored from a forged header overflows when the run goes on.
const MAX_COUNT: u64 = 1 << 53;

/// The header's counters within what the run can count on.
fn counters_in_range(h: &Header) -> Result<(), String> {
    let c = &h.counters;
    for (name, v) in [
        ("epoch", c.epoch),
        ("env_steps", c.env_steps),
        ("vector_steps", c.vector_steps),
        ("updates", c.updates),
        ("episodes", c.episodes),
        ("sac_updates", h.sac_updates),
    ]
    .into_iter()
    .chain(h.env.episodes.iter().map(|&e| ("env.episodes", e)))
    {
        if v > MAX_COUNT {
            return Err(format!(
                "header counter {name} = {v}: at most {MAX_COUNT} (2^53); a forged or damaged \
                 header"
            ));
        }
    }
    for (i, &t) in h.adam_steps.iter().enumerate() {
        if t > i32::MAX as u64 {
            return Err(format!(
                "header counter adam_steps[{i}] = {t}: at most {} (Adam's step exponent is an \
                 i32)",
                i32::MAX
            ));
        }
    }
    if let Some(&s) = h.env.steps.iter().find(|&&s| s == u32::MAX) {
        return Err(format!(
            "header env.steps holds {s}: an episode's step counter must be below {}",
            u32::MAX
        ));
    }
    if !(c.wall_s.is_finite() && c.wall_s >= 0.0) {
        return Err(format!(
            "header counter wall_s = {}: a finite time >= 0",
            c.wall_s
        ));
    }
    if let Some(x) = h
        .env
        .obs
        .iter()
        .chain(&h.env.returns)
        .find(|x| !x.is_finite())
    {
        return Err(format!(
            "header env state holds {x}: every value must be finite"
        ));
    }
    Ok(())
}

/// A checkpoint file read and verified (magic, lengths, checksum, header, tensor extents,
/// finite values), nothing restored yet.
struct Verified {
    header: Header,
    values: Vec<f32>,
}

fn read_verified(path: &Path) -> Result<Verified, CheckpointError> {
    let io = |source| CheckpointError::Io {
        path: path.to_path_buf(),
        source,
    };
    let invalid = |message: String| CheckpointError::Invalid {
        path: path.to_path_buf(),
        message,
    };
    let mut f = crate::files::open_regular(path).map_err(io)?;
    let size = f.metadata().map_err(io)?.len();
    let mut head = [0u8; MAGIC.len() + FIXED];
    let got = read_up_to(&mut f, &mut head).map_err(io)?;
    if got >= MAGIC_1.len() && head[..MAGIC_1.len()] == *MAGIC_1 {
        return Err(invalid(
            "written by an older psac (format 1, without a checksum); this psac reads format 2: \
             start the run again"
                .into(),
        ));
    }
    if got < MAGIC.len() || head[..MAGIC.len()] != *MAGIC {
        return Err(invalid("not a psac checkpoint (bad magic)".into()));
    }
    if got < head.len() {
        return Err(invalid(format!(
            "truncated: the file has {size} bytes, fewer than its {}-byte preamble",
            head.len()
        )));
    }
    let field = |at: usize| u64::from_le_bytes(head[at..at + 8].try_into().expect("8 bytes"));
    let (header_len, payload_len) = (field(MAGIC.len()), field(MAGIC.len() + 8));
    let crc = u32::from_le_bytes(
        head[MAGIC.len() + 16..MAGIC.len() + 20]
            .try_into()
            .expect("4 bytes"),
    );
    // The lengths must add up to the file's size before anything is allocated.
    let body = size - head.len() as u64;
    if header_len.checked_add(payload_len) != Some(body) {
        return Err(invalid(format!(
            "the file has {size} bytes but its preamble announces a {header_len}-byte header and \
             a {payload_len}-byte payload ({} bytes in all): truncated, extended or corrupted",
            (head.len() as u64)
                .saturating_add(header_len)
                .saturating_add(payload_len)
        )));
    }
    if payload_len % 4 != 0 {
        return Err(invalid(format!(
            "payload of {payload_len} bytes is not whole float32 values"
        )));
    }
    let mut json = vec![0u8; header_len as usize];
    f.read_exact(&mut json).map_err(io)?;
    let mut payload = vec![0u8; payload_len as usize];
    f.read_exact(&mut payload).map_err(io)?;
    let actual = crc32c::crc32c_append(crc32c::crc32c(&json), &payload);
    if actual != crc {
        return Err(invalid(format!(
            "checksum mismatch (stored {crc:#010x}, computed {actual:#010x}): the file was \
             corrupted or edited"
        )));
    }
    let header: Header =
        serde_json::from_slice(&json).map_err(|e| invalid(format!("bad header: {e}")))?;
    counters_in_range(&header).map_err(invalid)?;
    let values: Vec<f32> = payload
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    // The tensors are laid end to end: none may share values with another (a forged header
    // would load one tensor's weights into two).
    let mut extents: Vec<(u64, u64, &String)> = header
        .tensors
        .iter()
        .map(|(name, e)| (e.offset, e.offset.saturating_add(e.len), name))
        .collect();
    extents.sort();
    for pair in extents.windows(2) {
        if pair[1].0 < pair[0].1 {
            return Err(invalid(format!(
                "tensors {} and {} overlap (values {}..{} and {}..{}): a forged header",
                pair[0].2, pair[1].2, pair[0].0, pair[0].1, pair[1].0, pair[1].1
            )));
        }
    }
    for (name, e) in &header.tensors {
        let elems = e
            .shape
            .iter()
            .try_fold(1u64, |a, &d| a.checked_mul(d as u64));
        let end = e.offset.checked_add(e.len);
        if e.shape.len() != 3 || elems != Some(e.len) || end.is_none_or(|x| x > values.len() as u64)
        {
            return Err(invalid(format!(
                "tensor {name}: shape {:?}, offset {} and length {} do not fit the payload of {} values",
                e.shape,
                e.offset,
                e.len,
                values.len()
            )));
        }
        let v = &values[e.offset as usize..(e.offset + e.len) as usize];
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            let n = v.iter().filter(|x| !x.is_finite()).count();
            return Err(invalid(format!(
                "tensor {name} holds {n} non-finite value(s) (the first at index {i}, {}): \
                 refusing to restore it",
                v[i]
            )));
        }
    }
    let r = (
        header.replay_capacity,
        header.replay_protected,
        header.replay_pos,
        header.replay_len,
    );
    if r.3 > r.0 || r.1 > r.3 || r.2 > r.0 {
        return Err(invalid(format!(
            "replay ring (capacity {}, protected {}, position {}, length {}) is inconsistent",
            r.0, r.1, r.2, r.3
        )));
    }
    Ok(Verified { header, values })
}

/// Reads until `buf` is full or the file ends; the number of bytes read.
fn read_up_to(f: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match f.read(&mut buf[n..])? {
            0 => break,
            k => n += k,
        }
    }
    Ok(n)
}

/// The resolved config (TOML) a verified checkpoint was written under (empty when it holds
/// none).
pub fn saved_config(path: &Path) -> Result<String, CheckpointError> {
    Ok(read_verified(path)?.header.config)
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
    let invalid = |message: String| CheckpointError::Invalid {
        path: path.to_path_buf(),
        message,
    };
    let Verified { header: h, values } = read_verified(path)?;
    if h.members != sac.k {
        return Err(invalid(format!(
            "it holds {} member(s); the config asks for {}",
            h.members, sac.k
        )));
    }

    let tensor = |name: &str, expect: &[usize]| -> Result<Tensor<3>, CheckpointError> {
        let e = h
            .tensors
            .get(name)
            .ok_or_else(|| invalid(format!("tensor {name} missing")))?;
        if e.shape != expect {
            return Err(invalid(format!(
                "tensor {name} has shape {:?}, the config needs {expect:?}",
                e.shape
            )));
        }
        // Extents were checked against the payload by read_verified.
        let v = values[e.offset as usize..(e.offset + e.len) as usize].to_vec();
        Ok(Tensor::from_data(
            TensorData::new(v, [e.shape[0], e.shape[1], e.shape[2]]),
            device,
        ))
    };
    let restore = |prefix: &str, like: Vec<Tensor<3>>| -> Result<Vec<Tensor<3>>, CheckpointError> {
        like.iter()
            .enumerate()
            .map(|(i, t)| tensor(&format!("{prefix}.{i}"), &t.dims()))
            .collect()
    };
    sac.actor = Mlp::from_params(restore("actor", sac.actor.params())?);
    sac.critic = Mlp::from_params(restore("critic", sac.critic.params())?);
    sac.critic_target = Mlp::from_params(restore("critic_target", sac.critic_target.params())?);
    sac.log_alpha = tensor("log_alpha.0", &sac.log_alpha.dims())?;
    let opt = |name: &str, o: &mut Adam, t: u64| -> Result<(), CheckpointError> {
        o.m = restore(&format!("{name}.m"), o.m.clone())?;
        o.v = restore(&format!("{name}.v"), o.v.clone())?;
        o.t = t;
        Ok(())
    };
    opt("actor_opt", &mut sac.actor_opt, h.adam_steps[0])?;
    opt("critic_opt", &mut sac.critic_opt, h.adam_steps[1])?;
    opt("alpha_opt", &mut sac.alpha_opt, h.adam_steps[2])?;
    sac.updates = h.sac_updates;
    let Some(replay) = replay else {
        return Ok(Restored {
            counters: h.counters,
            env: h.env,
            stopped: h.stopped,
            replay_capacity: h.replay_capacity,
            saved_replay_capacity: h.replay_capacity,
        });
    };
    let mut capacity = h.replay_capacity;
    if let Some(g) = grow {
        if g.buffer_size < h.replay_capacity {
            return Err(invalid(format!(
                "sac.buffer_size = {}: the run's replay ring has {} rows of capacity ({} filled); \
                 it cannot shrink on resume: use at least {}",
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
    let k = replay.k;
    let mut columns: Vec<&[f32]> = Vec::new();
    for (name, width) in REPLAY_COLUMNS
        .into_iter()
        .zip(column_widths(replay.obs_width))
    {
        let e = h
            .tensors
            .get(name)
            .ok_or_else(|| invalid(format!("tensor {name} missing")))?;
        let expect = [k, h.replay_len, width];
        if e.shape != expect {
            return Err(invalid(format!(
                "tensor {name} has shape {:?}, the config needs {expect:?}",
                e.shape
            )));
        }
        // Extents were checked against the payload by read_verified.
        columns.push(&values[e.offset as usize..(e.offset + e.len) as usize]);
    }
    *replay = replay.emptied(capacity).map_err(|m| {
        invalid(format!(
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
        true => Some(tensor("replay.demo_return", &[k, h.replay_protected, 1])?),
        false => None,
    };
    Ok(Restored {
        counters: h.counters,
        env: h.env,
        stopped: h.stopped,
        replay_capacity: capacity,
        saved_replay_capacity: h.replay_capacity,
    })
}
