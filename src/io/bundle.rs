//! A container of named, checksummed byte parts: the file format of checkpoints and policy
//! files.
//!
//! One file holds any number of named byte parts, so the trainer can put its own state (RNG
//! states, counters, replay buffer, noise) next to the agent's in one self-describing unit and
//! write it atomically ([`write_atomic`]: temporary file in the same directory, `fsync`,
//! rename). Layout, all integers little endian:
//!
//! ```text
//! magic        16 bytes  "PRMDDPG-BUNDLE\0\0"
//! version      u32       BUNDLE_VERSION
//! part count   u32
//! per part:    u16 name length, name (UTF-8), u64 payload length, u32 CRC-32 of the payload
//! header CRC   u32       CRC-32 of every byte above
//! payloads     concatenated in table order; the file ends exactly after the last one
//! ```
//!
//! Reading checks the magic, the version, the header checksum, that the payload lengths add
//! up to the file's length (a truncated or padded file is refused) and every payload's CRC-32,
//! and names the file and the part in its [`Error::Checkpoint`].
//!

use std::path::Path;

use crate::error::{Error, Result};
use crate::io::{crc32, write_atomic};

/// Magic bytes opening a bundle file.
const MAGIC: &[u8; 16] = b"PRMDDPG-BUNDLE\0\0";
/// Version of the container layout.
pub const BUNDLE_VERSION: u32 = 1;
/// Largest bundle file read, bytes (10 GiB): the largest replay buffer a config allows
/// (`rl::replay::MAX_REPLAY_BYTES`, 8 GiB, which asserts that it fits) plus 2 GiB, more than
/// the networks and Adam states of the largest allowed hidden sizes take (about 0.8 GB).
pub const MAX_BUNDLE_BYTES: u64 = 10 << 30;
/// Named byte parts, kept in insertion order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Bundle {
    parts: Vec<(String, Vec<u8>)>,
}

impl Bundle {
    /// An empty bundle.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds or replaces the part `name`.
    pub fn insert(&mut self, name: impl Into<String>, bytes: Vec<u8>) {
        let name = name.into();
        match self.parts.iter_mut().find(|(n, _)| *n == name) {
            Some(slot) => slot.1 = bytes,
            None => self.parts.push((name, bytes)),
        }
    }

    /// The part `name`, if present.
    pub fn get(&self, name: &str) -> Option<&[u8]> {
        self.parts.iter().find(|(n, _)| n == name).map(|(_, b)| b.as_slice())
    }

    /// The part `name`, or an error naming `origin` and the missing part.
    pub fn require(&self, name: &str, origin: &Path) -> Result<&[u8]> {
        self.get(name).ok_or_else(|| {
            Error::checkpoint(origin, format!("part `{name}` is missing (parts present: {:?})", self.names()))
        })
    }

    /// Part names in order.
    pub fn names(&self) -> Vec<&str> {
        self.parts.iter().map(|(n, _)| n.as_str()).collect()
    }

    /// The container bytes (layout in the module docs).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut head = Vec::new();
        head.extend_from_slice(MAGIC);
        head.extend_from_slice(&BUNDLE_VERSION.to_le_bytes());
        head.extend_from_slice(&(self.parts.len() as u32).to_le_bytes());
        for (name, bytes) in &self.parts {
            head.extend_from_slice(&(name.len() as u16).to_le_bytes());
            head.extend_from_slice(name.as_bytes());
            head.extend_from_slice(&(bytes.len() as u64).to_le_bytes());
            head.extend_from_slice(&crc32(bytes).to_le_bytes());
        }
        let head_crc = crc32(&head);
        head.extend_from_slice(&head_crc.to_le_bytes());
        let total: usize = self.parts.iter().map(|(_, b)| b.len()).sum();
        head.reserve(total);
        for (_, bytes) in &self.parts {
            head.extend_from_slice(bytes);
        }
        head
    }

    /// Parses container bytes, checking every length and checksum. `origin` names the file in
    /// errors.
    pub fn from_bytes(bytes: &[u8], origin: &Path) -> Result<Self> {
        let bad = |msg: String| Error::checkpoint(origin, msg);
        let mut r = Reader { bytes, pos: 0 };
        let truncated = || bad("the file ends inside its header: it is truncated or not a checkpoint".into());
        if r.take(16).ok_or_else(truncated)? != MAGIC {
            return Err(bad("not a prm-ddpg checkpoint (bad magic bytes)".into()));
        }
        let version = r.u32().ok_or_else(truncated)?;
        if version != BUNDLE_VERSION {
            return Err(bad(crate::io::version_problem("checkpoint container", version.into(), BUNDLE_VERSION)));
        }
        let count = r.u32().ok_or_else(truncated)? as usize;
        let mut table = Vec::with_capacity(count.min(1024));
        for _ in 0..count {
            let name_len = r.u16().ok_or_else(truncated)? as usize;
            let name = r.take(name_len).ok_or_else(truncated)?;
            let len = r.u64().ok_or_else(truncated)?;
            let crc = r.u32().ok_or_else(truncated)?;
            table.push((name, len, crc));
        }
        let head_end = r.pos;
        let head_crc = r.u32().ok_or_else(truncated)?;
        if crc32(&bytes[..head_end]) != head_crc {
            return Err(bad("the part table is damaged (header checksum mismatch)".into()));
        }
        let payload = (bytes.len() - r.pos) as u64;
        // Checked: a damaged table may declare lengths whose sum overflows.
        let declared = table.iter().try_fold(0u64, |sum, t| sum.checked_add(t.1)).unwrap_or(u64::MAX);
        if payload != declared {
            return Err(bad(format!(
                "{payload} bytes of parts after the header, the table declares {declared}: the file is \
                 {}",
                if payload < declared { "truncated" } else { "longer than written (damaged)" }
            )));
        }
        let mut parts = Vec::with_capacity(table.len());
        for (name, len, crc) in table {
            let name = String::from_utf8(name.to_vec()).map_err(|_| bad("a part name is not UTF-8".into()))?;
            let data = r.take(len as usize).ok_or_else(truncated)?;
            let actual = crc32(data);
            if actual != crc {
                return Err(bad(format!("part `{name}` is damaged (CRC-32 {actual:08x}, expected {crc:08x})")));
            }
            parts.push((name, data.to_vec()));
        }
        Ok(Self { parts })
    }

    /// Writes the bundle to `path` atomically (see [`write_atomic`]).
    pub fn write(&self, path: &Path) -> Result<()> {
        write_atomic(path, &self.to_bytes())
    }

    /// Reads and checks the bundle at `path`. Reads the magic bytes first, so a file that is
    /// not a checkpoint (or a device such as `/dev/zero`) is refused after 16 bytes, and then
    /// at most [`MAX_BUNDLE_BYTES`].
    pub fn read(path: &Path) -> Result<Self> {
        use std::io::Read;
        let io = |e| Error::io(path, "cannot read checkpoint", e);
        let mut file = std::fs::File::open(path).map_err(io)?;
        let mut bytes = Vec::new();
        (&mut file).take(MAGIC.len() as u64).read_to_end(&mut bytes).map_err(io)?;
        if bytes.len() == MAGIC.len() && bytes == MAGIC {
            file.take(MAX_BUNDLE_BYTES).read_to_end(&mut bytes).map_err(io)?;
            if bytes.len() as u64 > MAX_BUNDLE_BYTES {
                return Err(Error::checkpoint(
                    path,
                    format!("larger than {MAX_BUNDLE_BYTES} bytes, the limit for a checkpoint (MAX_BUNDLE_BYTES)"),
                ));
            }
        }
        Self::from_bytes(&bytes, path)
    }
}

/// A cursor over bytes; `None` past the end.
struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let end = self.pos.checked_add(n)?;
        let out = self.bytes.get(self.pos..end)?;
        self.pos = end;
        Some(out)
    }
    fn u16(&mut self) -> Option<u16> {
        self.take(2).map(|b| u16::from_le_bytes([b[0], b[1]]))
    }
    fn u32(&mut self) -> Option<u32> {
        self.take(4).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
    fn u64(&mut self) -> Option<u64> {
        let b = self.take(8)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Some(u64::from_le_bytes(a))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::{remove_stale_temp_files, write_atomic};

    #[test]
    fn crc32_check_value() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
    }

    #[test]
    fn bundle_round_trip_and_damage() {
        let origin = Path::new("run/checkpoint.bin");
        let mut b = Bundle::new();
        b.insert("a", vec![1, 2, 3]);
        b.insert("trainer.rng", b"xyz".to_vec());
        b.insert("a", vec![4, 5]);
        assert_eq!(b.names(), ["a", "trainer.rng"]);
        let bytes = b.to_bytes();
        assert_eq!(Bundle::from_bytes(&bytes, origin).unwrap(), b);
        for cut in [1, 3, bytes.len() - 10] {
            let err = Bundle::from_bytes(&bytes[..bytes.len() - cut], origin).unwrap_err();
            assert!(err.to_string().contains("run/checkpoint.bin"), "{err}");
        }
        let mut flipped = bytes.clone();
        let last = flipped.len() - 1;
        flipped[last] ^= 0x40;
        let err = Bundle::from_bytes(&flipped, origin).unwrap_err().to_string();
        assert!(err.contains("`trainer.rng` is damaged"), "{err}");
        assert!(b.require("nope", origin).is_err());
    }

    /// Regression: declared part lengths whose sum overflows `u64` (a damaged or hostile
    /// table with a valid header checksum) wrapped around in the length check.
    #[test]
    fn overflowing_part_lengths_are_refused() {
        let origin = Path::new("run/checkpoint.bin");
        let mut head = Vec::new();
        head.extend_from_slice(MAGIC);
        head.extend_from_slice(&BUNDLE_VERSION.to_le_bytes());
        head.extend_from_slice(&2u32.to_le_bytes());
        for (name, len) in [("a", u64::MAX), ("b", 2)] {
            head.extend_from_slice(&1u16.to_le_bytes());
            head.extend_from_slice(name.as_bytes());
            head.extend_from_slice(&len.to_le_bytes());
            head.extend_from_slice(&0u32.to_le_bytes());
        }
        let crc = crc32(&head);
        head.extend_from_slice(&crc.to_le_bytes());
        head.push(0); // one payload byte: u64::MAX + 2 wraps to 1
        let err = Bundle::from_bytes(&head, origin).unwrap_err().to_string();
        assert!(err.contains("run/checkpoint.bin") && err.contains("truncated"), "{err}");
    }

    #[test]
    fn atomic_writes_leave_no_temporary_file_and_stale_ones_are_removed() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("checkpoint.bin");
        write_atomic(&path, b"one").unwrap();
        write_atomic(&path, b"two").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"two");
        let names = |d: &Path| {
            let mut v: Vec<String> =
                std::fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
            v.sort();
            v
        };
        assert_eq!(names(dir.path()), ["checkpoint.bin"]);
        // What killed writers leave behind, plus look-alikes that are not ours.
        for n in [".checkpoint.bin.tmp-123", ".best.bin.tmp-9", ".x.tmp-", "keep.tmp-1", ".y.tmp-12a"] {
            std::fs::write(dir.path().join(n), b"partial").unwrap();
        }
        assert_eq!(remove_stale_temp_files(dir.path()), 2);
        assert_eq!(names(dir.path()), [".x.tmp-", ".y.tmp-12a", "checkpoint.bin", "keep.tmp-1"]);
        // A failed write names the destination and leaves it as it was.
        let err = write_atomic(&dir.path().join("no-such-dir").join("f.bin"), b"x").unwrap_err().to_string();
        assert!(err.contains("no-such-dir/f.bin") && err.contains("cannot create"), "{err}");
    }
}
