//! TensorBoard event files (`events.out.tfevents.*`): scalars as TensorBoard, Stable-Baselines3
//! and CleanRL write them, so a run can be watched with `tensorboard --logdir runs/`.
//!
//! The format is small and stable, so it is written here rather than through a protobuf
//! crate: a file is a sequence of TFRecords (`u64` length, masked CRC-32C of the length, the
//! bytes, masked CRC-32C of the bytes), each holding an `Event` protocol buffer: `wall_time`
//! (field 1, double), `step` (2, int64), `file_version` (3, string; the first record says
//! `brain.Event:2`) or `summary` (5), a `Summary` of `Value`s with `tag` (1, string) and
//! `simple_value` (2, float); after the version, a `session_log` (6) of status START (1) at the
//! step the invocation starts from, which tells TensorBoard to drop events of earlier files at
//! or past that step (what a resumed run logged after its checkpoint and will log again).
//! [`read_scalars`] reads back exactly what [`EventWriter`] writes, checking every checksum.

use std::io::Write;
use std::path::{Path, PathBuf};

use super::crc::crc32c;
use super::protobuf::{bytes_field as length_delimited, varint};
use crate::error::{Error, Result};

/// The version string of the first record, as TensorBoard expects it.
const FILE_VERSION: &str = "brain.Event:2";
/// Largest record [`read_scalars`] accepts, bytes: a scalar event is under 100.
const MAX_RECORD_BYTES: u64 = 1 << 20;
/// Largest event file [`read_scalars`] reads.
const MAX_FILE_BYTES: u64 = 1 << 30;

/// TFRecord's masking of a CRC, so a CRC of data holding CRCs stays well mixed.
fn masked(crc: u32) -> u32 {
    crc.rotate_right(15).wrapping_add(0xa282_ead8)
}

/// One `Event` with its wall time and step and, as `body`, either a file version or a summary.
fn event(wall_time: f64, step: u64, body: (u32, &[u8])) -> Vec<u8> {
    let mut e = Vec::with_capacity(32 + body.1.len());
    e.push(1 << 3 | 1);
    e.extend_from_slice(&wall_time.to_le_bytes());
    e.push(2 << 3);
    varint(step, &mut e);
    length_delimited(body.0, body.1, &mut e);
    e
}

/// A `Summary` of one scalar.
fn scalar_summary(tag: &str, value: f32) -> Vec<u8> {
    let mut v = Vec::with_capacity(tag.len() + 8);
    length_delimited(1, tag.as_bytes(), &mut v);
    v.push(2 << 3 | 5);
    v.extend_from_slice(&value.to_le_bytes());
    let mut s = Vec::with_capacity(v.len() + 2);
    length_delimited(1, &v, &mut s);
    s
}

/// Appends scalars to a new event file of a directory.
pub struct EventWriter {
    path: PathBuf,
    out: std::io::BufWriter<std::fs::File>,
}

impl EventWriter {
    /// A new event file in `dir` named after `wall_time` (seconds since 1970) and this process,
    /// as TensorBoard names them, so every invocation of a resumed run adds its own file,
    /// starting at `start_step`.
    pub fn create(dir: &Path, wall_time: f64, start_step: u64) -> Result<Self> {
        let name = format!("events.out.tfevents.{:010}.prm-ddpg.{}", wall_time as u64, std::process::id());
        let path = dir.join(name);
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(|e| Error::io(&path, "cannot create the TensorBoard event file", e))?;
        let mut w = Self { path, out: std::io::BufWriter::new(file) };
        w.record(&event(wall_time, 0, (3, FILE_VERSION.as_bytes())))?;
        let mut start = Vec::new();
        start.extend_from_slice(&[1 << 3, 1]); // SessionLog.status = START
        w.record(&event(wall_time, start_step, (6, &start)))?;
        Ok(w)
    }

    /// The file written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes the scalar `value` of `tag` at `step`.
    pub fn scalar(&mut self, tag: &str, step: u64, value: f32, wall_time: f64) -> Result<()> {
        self.record(&event(wall_time, step, (5, &scalar_summary(tag, value))))
    }

    /// Writes out and syncs the file.
    pub fn flush(&mut self) -> Result<()> {
        self.out.flush().map_err(|e| Error::io(&self.path, "cannot write", e))?;
        self.out.get_ref().sync_data().map_err(|e| Error::io(&self.path, "cannot sync", e))
    }

    fn record(&mut self, data: &[u8]) -> Result<()> {
        let len = (data.len() as u64).to_le_bytes();
        let mut r = Vec::with_capacity(data.len() + 16);
        r.extend_from_slice(&len);
        r.extend_from_slice(&masked(crc32c(&len)).to_le_bytes());
        r.extend_from_slice(data);
        r.extend_from_slice(&masked(crc32c(data)).to_le_bytes());
        self.out.write_all(&r).map_err(|e| Error::io(&self.path, "cannot write", e))
    }
}

/// One scalar read back: tag, step, value.
pub type Scalar = (String, u64, f32);

/// Reads a protobuf varint at `*at`.
fn read_varint(b: &[u8], at: &mut usize) -> Option<u64> {
    let mut v = 0u64;
    for shift in (0..64).step_by(7) {
        let byte = *b.get(*at)?;
        *at += 1;
        v |= u64::from(byte & 0x7f) << shift;
        if byte & 0x80 == 0 {
            return Some(v);
        }
    }
    None
}

/// The fields of one protobuf message: (field number, wire type, bytes or value).
fn fields(b: &[u8]) -> Option<Vec<(u32, &[u8], u64)>> {
    let mut at = 0;
    let mut out = Vec::new();
    while at < b.len() {
        let key = read_varint(b, &mut at)?;
        let (field, wire) = ((key >> 3) as u32, key & 7);
        match wire {
            0 => out.push((field, &b[at..at], read_varint(b, &mut at)?)),
            1 => {
                let v = b.get(at..at + 8)?;
                at += 8;
                out.push((field, v, 0));
            }
            2 => {
                let n = read_varint(b, &mut at)? as usize;
                let v = b.get(at..at.checked_add(n)?)?;
                at += n;
                out.push((field, v, 0));
            }
            5 => {
                let v = b.get(at..at + 4)?;
                at += 4;
                out.push((field, v, 0));
            }
            _ => return None,
        }
    }
    Some(out)
}

/// Every scalar of the event file at `path`, in file order. Fails naming the file and the
/// record on a bad checksum, a truncated record or an event that is not protobuf.
pub fn read_scalars(path: &Path) -> Result<Vec<Scalar>> {
    let size = std::fs::metadata(path).map_err(|e| Error::io(path, "cannot read", e))?.len();
    if size > MAX_FILE_BYTES {
        return Err(Error::parse(path, format!("{size} bytes: larger than an event file of ours can be")));
    }
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, "cannot read", e))?;
    let mut out = Vec::new();
    let (mut at, mut k) = (0usize, 0usize);
    while at < bytes.len() {
        let bad = |why: &str| Error::parse(path, format!("record {k} at byte {at}: {why}"));
        let head = bytes.get(at..at + 12).ok_or_else(|| bad("truncated length"))?;
        let len = u64::from_le_bytes(head[..8].try_into().map_err(|_| bad("truncated length"))?);
        if masked(crc32c(&head[..8])).to_le_bytes() != head[8..12] {
            return Err(bad("length checksum does not match"));
        }
        if len > MAX_RECORD_BYTES {
            return Err(bad("record too long"));
        }
        let start = at + 12;
        let data = bytes.get(start..start + len as usize).ok_or_else(|| bad("truncated record"))?;
        let crc = bytes.get(start + len as usize..start + len as usize + 4).ok_or_else(|| bad("truncated record"))?;
        if masked(crc32c(data)).to_le_bytes() != crc {
            return Err(bad("data checksum does not match"));
        }
        let event = fields(data).ok_or_else(|| bad("not an Event"))?;
        let step = event.iter().find(|f| f.0 == 2).map_or(0, |f| f.2);
        for (_, summary, _) in event.iter().filter(|f| f.0 == 5) {
            for (_, value, _) in fields(summary).ok_or_else(|| bad("not a Summary"))?.iter().filter(|f| f.0 == 1) {
                let v = fields(value).ok_or_else(|| bad("not a Summary.Value"))?;
                let tag = v.iter().find(|f| f.0 == 1).map(|f| String::from_utf8_lossy(f.1).into_owned());
                let simple = v.iter().find(|f| f.0 == 2 && f.1.len() == 4);
                if let (Some(tag), Some(s)) = (tag, simple) {
                    out.push((tag, step, f32::from_le_bytes([s.1[0], s.1[1], s.1[2], s.1[3]])));
                }
            }
        }
        at = start + len as usize + 4;
        k += 1;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scalars_read_back_as_written_and_damage_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let mut w = EventWriter::create(dir.path(), 1_700_000_000.5, 0).unwrap();
        w.scalar("eval/success_rate", 5000, 0.75, 1_700_000_001.0).unwrap();
        w.scalar("train/critic_loss", 1 << 40, -2.5e-3, 1_700_000_002.0).unwrap();
        w.flush().unwrap();
        let path = w.path().to_path_buf();
        let got = read_scalars(&path).unwrap();
        assert_eq!(got, vec![("eval/success_rate".into(), 5000, 0.75), ("train/critic_loss".into(), 1 << 40, -2.5e-3)]);
        let mut bytes = std::fs::read(&path).unwrap();
        let n = bytes.len();
        bytes[n - 6] ^= 1;
        std::fs::write(&path, &bytes).unwrap();
        assert!(read_scalars(&path).unwrap_err().to_string().contains("checksum"));
        std::fs::write(&path, &bytes[..n - 3]).unwrap();
        assert!(read_scalars(&path).unwrap_err().to_string().contains("truncated"));
    }
}
