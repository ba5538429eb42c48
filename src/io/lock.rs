//! An exclusive lock on a run directory for a process's lifetime.
//!
//! Two `train` processes writing into one directory would leave the checkpoint and logs of one
//! beside the `best.bin` of the other. The lock is an OS file lock (`flock` on Unix), so the
//! operating system releases it when the process exits or crashes: no stale lock to clean up.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// The lock file's name inside the locked directory; it holds the holder's process id.
pub const LOCK_FILE: &str = "run.lock";

/// Holds the lock on a directory until dropped (or the process ends).
#[derive(Debug)]
pub struct DirLock {
    _file: File,
    path: PathBuf,
}

impl DirLock {
    /// Takes the lock on `dir` (which must exist) without waiting; fails with the holder's
    /// process id when another process has it. `what` names the user of the directory in the
    /// message (`train`).
    pub fn acquire(dir: &Path, what: &str) -> Result<Self> {
        let path = dir.join(LOCK_FILE);
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(|e| Error::io(&path, "cannot open the lock file", e))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => {
                let mut holder = String::new();
                let _ = file.read_to_string(&mut holder);
                let pid = holder.trim();
                let pid = if pid.is_empty() { "unknown".to_string() } else { pid.to_string() };
                return Err(Error::Usage(format!(
                    "{} is in use by another {what} (process {pid}): wait for it to finish or stop it, or choose \
                     another directory",
                    dir.display()
                )));
            }
            Err(TryLockError::Error(e)) => return Err(Error::io(&path, "cannot lock", e)),
        }
        let written = file
            .set_len(0)
            .and_then(|_| file.rewind())
            .and_then(|_| write!(file, "{}", std::process::id()))
            .and_then(|_| file.flush());
        written.map_err(|e| Error::io(&path, "cannot write the lock file", e))?;
        Ok(Self { _file: file, path })
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_on_the_same_directory_is_refused_with_the_holder() {
        let dir = tempfile::tempdir().unwrap();
        let first = DirLock::acquire(dir.path(), "train").unwrap();
        let e = DirLock::acquire(dir.path(), "train").unwrap_err().to_string();
        assert!(e.contains(&format!("process {}", std::process::id())) && e.contains("in use"), "{e}");
        assert_eq!(std::fs::read_to_string(first.path()).unwrap(), std::process::id().to_string());
        drop(first);
        DirLock::acquire(dir.path(), "train").unwrap();
    }
}
