//! Reading a checkpoint file and verifying it (magic, lengths, checksum, header, tensor
//! extents, finite values) before anything is restored.

use super::{CheckpointError, Header, FIXED, MAGIC, MAGIC_1};
use std::io::Read;
use std::path::Path;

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
pub(super) struct Verified {
    pub(super) header: Header,
    pub(super) values: Vec<f32>,
}

/// The file's header (JSON) and payload, after its magic, lengths and checksum.
fn read_frame(path: &Path) -> Result<(Vec<u8>, Vec<u8>), CheckpointError> {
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
    Ok((json, payload))
}

/// The tensors' extents within the payload (none overlapping), their values finite, and the
/// replay ring's positions consistent.
fn check_payload(header: &Header, values: &[f32]) -> Result<(), String> {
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
            return Err(format!(
                "tensors {} and {} overlap (values {}..{} and {}..{}): a forged header",
                pair[0].2, pair[1].2, pair[0].0, pair[0].1, pair[1].0, pair[1].1
            ));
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
            return Err(format!(
                "tensor {name}: shape {:?}, offset {} and length {} do not fit the payload of {} values",
                e.shape,
                e.offset,
                e.len,
                values.len()
            ));
        }
        let v = &values[e.offset as usize..(e.offset + e.len) as usize];
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            let n = v.iter().filter(|x| !x.is_finite()).count();
            return Err(format!(
                "tensor {name} holds {n} non-finite value(s) (the first at index {i}, {}): \
                 refusing to restore it",
                v[i]
            ));
        }
    }
    let r = (
        header.replay_capacity,
        header.replay_protected,
        header.replay_pos,
        header.replay_len,
    );
    if r.3 > r.0 || r.1 > r.3 || r.2 > r.0 {
        return Err(format!(
            "replay ring (capacity {}, protected {}, position {}, length {}) is inconsistent",
            r.0, r.1, r.2, r.3
        ));
    }
    Ok(())
}

pub(super) fn read_verified(path: &Path) -> Result<Verified, CheckpointError> {
    let invalid = |message: String| CheckpointError::Invalid {
        path: path.to_path_buf(),
        message,
    };
    let (json, payload) = read_frame(path)?;
    let header: Header =
        serde_json::from_slice(&json).map_err(|e| invalid(format!("bad header: {e}")))?;
    counters_in_range(&header).map_err(invalid)?;
    let values: Vec<f32> = payload
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    check_payload(&header, &values).map_err(invalid)?;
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
