//! TensorBoard event files (`DIR/tb/`): the scalars of each metrics row, readable by
//! `tensorboard --logdir DIR/tb` and by anything that reads TFRecord `Event` protos.
//!
//! A file is a sequence of TFRecords: `u64 length`, `u32 masked CRC-32C of the length`,
//! `length` bytes of data, `u32 masked CRC-32C of the data` (little-endian). Each record is
//! one `tensorflow.Event` protobuf: the first holds `file_version = "brain.Event:2"`, each
//! later one a `Summary` of `simple_value` scalars at one step. The few protobuf fields are
//! written here by hand (no protobuf toolchain); the CRC is the `crc32c` crate's.

use std::io::Write;
use std::path::Path;

/// `tensorflow.Event` field numbers and wire types, as tags.
const EVENT_WALL_TIME: u8 = 0x09; // 1: double
const EVENT_STEP: u8 = 0x10; // 2: int64
const EVENT_FILE_VERSION: u8 = 0x1a; // 3: string
const EVENT_SUMMARY: u8 = 0x2a; // 5: Summary
const SUMMARY_VALUE: u8 = 0x0a; // Summary 1: repeated Value
const VALUE_TAG: u8 = 0x0a; // Value 1: string
const VALUE_SIMPLE: u8 = 0x15; // Value 2: float

/// The version string TensorBoard expects in a file's first event.
pub const FILE_VERSION: &str = "brain.Event:2";

/// The name of the one event file of a run's `tb/` (or `tb/member-M/`) directory. TensorBoard
/// reads every file whose name contains `tfevents`.
pub const FILE_NAME: &str = "events.out.tfevents.psac";

/// TFRecord's CRC mask.
pub fn masked_crc(bytes: &[u8]) -> u32 {
    let c = crc32c::crc32c(bytes);
    c.rotate_right(15).wrapping_add(0xa282_ead8)
}

fn varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

fn bytes_field(out: &mut Vec<u8>, tag: u8, b: &[u8]) {
    out.push(tag);
    varint(out, b.len() as u64);
    out.extend_from_slice(b);
}

/// One event: at `wall_time` (s) and `step`, either the file version or scalars.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    /// Seconds (TensorBoard's wall time).
    pub wall_time: f64,
    /// The global step (env steps).
    pub step: i64,
    /// `Some` for the file's first event.
    pub file_version: Option<String>,
    /// (tag, value) pairs.
    pub scalars: Vec<(String, f32)>,
}

impl Event {
    /// The protobuf encoding.
    pub fn encode(&self) -> Vec<u8> {
        let mut e = vec![EVENT_WALL_TIME];
        e.extend_from_slice(&self.wall_time.to_le_bytes());
        e.push(EVENT_STEP);
        varint(&mut e, self.step as u64);
        if let Some(v) = &self.file_version {
            bytes_field(&mut e, EVENT_FILE_VERSION, v.as_bytes());
        }
        if !self.scalars.is_empty() {
            let mut summary = Vec::new();
            for (tag, x) in &self.scalars {
                let mut value = Vec::new();
                bytes_field(&mut value, VALUE_TAG, tag.as_bytes());
                value.push(VALUE_SIMPLE);
                value.extend_from_slice(&x.to_le_bytes());
                bytes_field(&mut summary, SUMMARY_VALUE, &value);
            }
            bytes_field(&mut e, EVENT_SUMMARY, &summary);
        }
        e
    }
}

/// One TFRecord around `data`.
pub fn record(data: &[u8]) -> Vec<u8> {
    let len = (data.len() as u64).to_le_bytes();
    let mut r = Vec::with_capacity(data.len() + 16);
    r.extend_from_slice(&len);
    r.extend_from_slice(&masked_crc(&len).to_le_bytes());
    r.extend_from_slice(data);
    r.extend_from_slice(&masked_crc(data).to_le_bytes());
    r
}

/// The file's first record.
pub fn header() -> Vec<u8> {
    record(
        &Event {
            wall_time: 0.0,
            step: 0,
            file_version: Some(FILE_VERSION.into()),
            scalars: Vec::new(),
        }
        .encode(),
    )
}

/// Appends records to `path` and flushes them to disk.
pub fn append(path: &Path, records: &[u8]) -> std::io::Result<()> {
    let named = crate::files::named(path);
    let mut f = crate::files::open_append(path).map_err(&named)?;
    f.write_all(records).map_err(&named)?;
    f.sync_data().map_err(&named)
}

/// Reads an event file back, checking every record's two CRCs: the events in order, or what
/// is wrong and at which byte.
pub fn read(bytes: &[u8]) -> Result<Vec<Event>, String> {
    let mut at = 0usize;
    let mut events = Vec::new();
    while at < bytes.len() {
        let head = bytes
            .get(at..at + 12)
            .ok_or(format!("byte {at}: a record header is cut short"))?;
        let len_bytes = &head[..8];
        let len = u64::from_le_bytes(len_bytes.try_into().expect("8 bytes"));
        if u32::from_le_bytes(head[8..12].try_into().expect("4 bytes")) != masked_crc(len_bytes) {
            return Err(format!("byte {at}: the length's CRC does not match"));
        }
        let len = usize::try_from(len)
            .ok()
            .filter(|&l| l <= bytes.len())
            .ok_or(format!("byte {at}: length {len} runs past the file"))?;
        let data = bytes
            .get(at + 12..at + 12 + len)
            .ok_or(format!("byte {at}: the record's data is cut short"))?;
        let crc = bytes
            .get(at + 12 + len..at + 16 + len)
            .ok_or(format!("byte {at}: the record's CRC is cut short"))?;
        if u32::from_le_bytes(crc.try_into().expect("4 bytes")) != masked_crc(data) {
            return Err(format!("byte {at}: the data's CRC does not match"));
        }
        events.push(decode(data).map_err(|e| format!("byte {at}: {e}"))?);
        at += 16 + len;
    }
    Ok(events)
}

/// A protobuf reader over the few fields written here.
struct Proto<'a> {
    b: &'a [u8],
    at: usize,
}

impl<'a> Proto<'a> {
    fn byte(&mut self) -> Result<u8, String> {
        let v = *self.b.get(self.at).ok_or("message cut short")?;
        self.at += 1;
        Ok(v)
    }
    fn varint(&mut self) -> Result<u64, String> {
        let mut v = 0u64;
        for shift in (0..64).step_by(7) {
            let b = self.byte()?;
            v |= u64::from(b & 0x7f) << shift;
            if b < 0x80 {
                return Ok(v);
            }
        }
        Err("varint too long".into())
    }
    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        let s = self
            .b
            .get(self.at..self.at.saturating_add(n))
            .ok_or("message cut short")?;
        self.at += n;
        Ok(s)
    }
    fn sub(&mut self) -> Result<&'a [u8], String> {
        let n = self.varint()? as usize;
        self.take(n)
    }
    fn done(&self) -> bool {
        self.at >= self.b.len()
    }
}

fn text(b: &[u8]) -> Result<String, String> {
    String::from_utf8(b.to_vec()).map_err(|_| "a string is not UTF-8".to_string())
}

fn decode(data: &[u8]) -> Result<Event, String> {
    let mut p = Proto { b: data, at: 0 };
    let mut e = Event {
        wall_time: 0.0,
        step: 0,
        file_version: None,
        scalars: Vec::new(),
    };
    while !p.done() {
        match p.byte()? {
            EVENT_WALL_TIME => {
                e.wall_time = f64::from_le_bytes(p.take(8)?.try_into().expect("8 bytes"))
            }
            EVENT_STEP => e.step = p.varint()? as i64,
            EVENT_FILE_VERSION => e.file_version = Some(text(p.sub()?)?),
            EVENT_SUMMARY => {
                let mut s = Proto { b: p.sub()?, at: 0 };
                while !s.done() {
                    if s.byte()? != SUMMARY_VALUE {
                        return Err("unexpected field in Summary".into());
                    }
                    let mut v = Proto { b: s.sub()?, at: 0 };
                    let (mut tag, mut x) = (None, None);
                    while !v.done() {
                        match v.byte()? {
                            VALUE_TAG => tag = Some(text(v.sub()?)?),
                            VALUE_SIMPLE => {
                                x = Some(f32::from_le_bytes(
                                    v.take(4)?.try_into().expect("4 bytes"),
                                ))
                            }
                            t => return Err(format!("unexpected field tag {t:#x} in Value")),
                        }
                    }
                    e.scalars.push((
                        tag.ok_or("a Value without a tag")?,
                        x.ok_or("a Value without simple_value")?,
                    ));
                }
            }
            t => return Err(format!("unexpected field tag {t:#x} in Event")),
        }
    }
    Ok(e)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32c_matches_the_published_check_value() {
        // CRC-32C("123456789") = 0xE3069283 (RFC 3720's check value).
        assert_eq!(crc32c::crc32c(b"123456789"), 0xE306_9283);
    }

    #[test]
    fn an_event_encodes_and_decodes_to_itself() {
        let e = Event {
            wall_time: 12.5,
            step: 300_000,
            file_version: None,
            scalars: vec![("rollout/ep_rew_mean".into(), -3.25), ("a/b".into(), 1e-7)],
        };
        let mut file = header();
        file.extend(record(&e.encode()));
        let back = read(&file).unwrap();
        assert_eq!(back.len(), 2);
        assert_eq!(back[0].file_version.as_deref(), Some(FILE_VERSION));
        assert_eq!(back[1], e);
        // One flipped bit in the data is caught by its CRC.
        let n = file.len();
        file[n - 8] ^= 1;
        assert!(read(&file).unwrap_err().contains("CRC"));
    }
}
