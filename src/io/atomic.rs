//! Atomic file writes: a crash leaves the old file or the new one, never a torn one.

use std::io::Write;
use std::path::Path;

use crate::error::{Error, Result};

/// The temporary file [`write_atomic`] writes before renaming it to `path`:
/// `.NAME.tmp-PID` in the same directory.
fn temp_path(path: &Path) -> std::path::PathBuf {
    let dir = parent_dir(path);
    let file_name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    dir.join(format!(".{file_name}{TEMP_MARK}{}", std::process::id()))
}

/// What separates the file name from the process id in a temporary file's name.
const TEMP_MARK: &str = ".tmp-";

fn parent_dir(path: &Path) -> &Path {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    }
}

/// Writes `bytes` to `path` so that a crash leaves either the old file or the new one: write
/// a temporary file in the same directory, `fsync` it, rename it over `path`, `fsync` the
/// directory (where the platform allows). On failure (disk full, read-only directory, ...) the
/// temporary file is removed, `path` is untouched, and the error names `path`.
///
/// A process killed during the write leaves its temporary file behind (`.NAME.tmp-PID`);
/// [`remove_stale_temp_files`] clears them.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = parent_dir(path);
    let tmp = temp_path(path);
    let result = (|| {
        let mut f = std::fs::File::create(&tmp).map_err(|e| {
            Error::io(path, "cannot create a temporary file to write (any previous version is unchanged)", e)
        })?;
        f.write_all(bytes).map_err(|e| Error::io(path, "cannot write (any previous version is unchanged)", e))?;
        f.sync_all().map_err(|e| Error::io(path, "cannot flush to disk (any previous version is unchanged)", e))?;
        pause_before_rename(path);
        std::fs::rename(&tmp, path).map_err(|e| Error::io(path, "cannot rename the temporary file to", e))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result?;
    if let Ok(d) = std::fs::File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

/// Removes the temporary files that [`write_atomic`] calls killed mid-write left in `dir`
/// (names `.NAME.tmp-PID`), so that repeated crashes do not fill the disk with partial
/// checkpoints. Call it only when no other process writes into `dir`. Best effort: returns
/// how many were removed and ignores files it cannot remove (a later write reports the
/// problem with its path).
pub fn remove_stale_temp_files(dir: &Path) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else { return 0 };
    let mut removed = 0;
    for entry in entries.flatten() {
        let name = entry.file_name();
        let name = name.to_string_lossy();
        let stale = name.starts_with('.')
            && name
                .rsplit_once(TEMP_MARK)
                .is_some_and(|(_, pid)| !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit()));
        if stale && entry.file_type().is_ok_and(|t| t.is_file()) && std::fs::remove_file(entry.path()).is_ok() {
            removed += 1;
        }
    }
    removed
}

/// Test hook: `PRM_DDPG_TEST_PAUSE_BEFORE_RENAME=NAME:MS` makes [`write_atomic`] wait `MS`
/// milliseconds (at most [`MAX_TEST_PAUSE_MS`]) after the temporary file of a file named `NAME`
/// is complete and before the rename, so the crash tests can kill a process in the middle of a
/// write every time rather than by luck. It only delays; a malformed value is ignored.
pub const PAUSE_ENV: &str = "PRM_DDPG_TEST_PAUSE_BEFORE_RENAME";

/// Longest pause [`PAUSE_ENV`] can ask for, milliseconds.
pub const MAX_TEST_PAUSE_MS: u64 = 10_000;

fn pause_before_rename(path: &Path) {
    let Ok(spec) = std::env::var(PAUSE_ENV) else { return };
    let Some((name, ms)) = spec.rsplit_once(':') else { return };
    let (Some(file), Ok(ms)) = (path.file_name(), ms.parse::<u64>()) else { return };
    if file.to_string_lossy() == name {
        std::thread::sleep(std::time::Duration::from_millis(ms.min(MAX_TEST_PAUSE_MS)));
    }
}
