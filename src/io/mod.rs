//! Bounded file input and crash-safe output: the leaf every layer reads and writes through.
//!
//! - text files read with a size limit ([`read_text_limited`]), so a huge file or a device
//!   is refused without being loaded, and TOML parsed with the file named in the error;
//! - [`write_atomic`]: a crash leaves the old file or the new one;
//! - [`Bundle`]: the checksummed container of checkpoints and policy files;
//! - [`crc32`], the checksum both use;
//! - [`tfevents`]: TensorBoard event files.

mod atomic;
mod bundle;
mod crc;
mod lock;
pub mod protobuf;
pub mod tfevents;

use std::path::Path;

use serde::Deserialize;

use crate::error::{Error, Result};

pub use crate::error::{MAX_QUOTED_CHARS, shorten};
pub use atomic::{PAUSE_ENV, remove_stale_temp_files, write_atomic};
pub use bundle::{BUNDLE_VERSION, Bundle, MAX_BUNDLE_BYTES};
pub use crc::{crc32, crc32c};
pub use lock::{DirLock, LOCK_FILE};

/// Largest experiment (or other TOML settings) file accepted, bytes (1 MiB; `configs/ddpg.toml`
/// is about 6 KB). Checked before parsing, so a huge file or a device is refused without being
/// loaded.
pub const MAX_CONFIG_FILE_BYTES: u64 = 1 << 20;

/// Reads a whole text file, naming it in the error.
pub fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| Error::io(path, "cannot read", e))
}

/// Reads a text file of at most `limit` bytes, naming it in the error. Reads no more than
/// `limit + 1` bytes, so a huge file (or a device such as `/dev/zero`) is refused without
/// being loaded; `what` names the kind of file in the message (`map file`, ...).
pub fn read_text_limited(path: &Path, limit: u64, what: &str) -> Result<String> {
    use std::io::Read;
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, "cannot read", e))?;
    let mut bytes = Vec::new();
    file.take(limit.saturating_add(1)).read_to_end(&mut bytes).map_err(|e| Error::io(path, "cannot read", e))?;
    if bytes.len() as u64 > limit {
        return Err(Error::parse(path, format!("the file is larger than {limit} bytes, the limit for a {what}")));
    }
    String::from_utf8(bytes).map_err(|e| {
        Error::parse(
            path,
            format!("the file is not UTF-8 text (invalid byte at offset {})", e.utf8_error().valid_up_to()),
        )
    })
}

/// What to say when a file's format version is not the one this build reads: a newer file
/// asks for a newer prm-ddpg, an older one says it is no longer read.
pub fn version_problem(what: &str, found: u64, reads: u32) -> String {
    if found > u64::from(reads) {
        format!(
            "was made by a newer version of prm-ddpg: {what} version {found}, this build reads version {reads}; \
             update prm-ddpg to read it"
        )
    } else {
        format!(
            "was made by an older version of prm-ddpg: {what} version {found}, this build reads version {reads} \
             and no longer the older one"
        )
    }
}

/// The whole number in field `field` of a JSON object, read without parsing the object into
/// its type: so a file of another format version is refused by its version rather than by a
/// parse error about a field that version changed, and a step can be shown cheaply.
pub fn json_u64(bytes: &[u8], field: &str) -> Option<u64> {
    let value: serde_json::Value = serde_json::from_slice(bytes).ok()?;
    value.get(field)?.as_u64()
}

/// Parses a TOML file into `T`, naming the file (and the line, from the TOML parser) on error.
pub fn parse_toml_file<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T> {
    let text = read_text_limited(path, MAX_CONFIG_FILE_BYTES, "settings file")?;
    parse_toml_str(&text, path)
}

/// Parses TOML text that came from `path` (used for messages only).
pub fn parse_toml_str<T: for<'de> Deserialize<'de>>(text: &str, path: &Path) -> Result<T> {
    toml::from_str(text).map_err(|e| Error::parse(path, e.to_string().trim_end().to_string()))
}
