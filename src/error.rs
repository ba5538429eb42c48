//! One error type for the whole crate.
//!
//! Every variant that comes from user input names the file it came from, the key or place
//! inside it, and what would be accepted, so a user can fix the input without reading code.

use std::path::{Path, PathBuf};

/// The crate's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// A problem with one field of a configuration or map, before the file name is attached.
///
/// Validation code returns this; the loader that knows the file wraps it in
/// [`Error::Invalid`].
#[derive(Debug, Clone, PartialEq)]
pub struct FieldError {
    /// Dotted key, for example `lidar.beams`.
    pub key: String,
    /// The offending value as the user wrote it (or a short rendering of it).
    pub value: String,
    /// What is wrong and what is allowed, for example `must be at least 1`.
    pub problem: String,
}

impl FieldError {
    /// Builds a field error from anything printable.
    pub fn new(key: impl Into<String>, value: impl std::fmt::Display, problem: impl Into<String>) -> Self {
        // A 500 KB string or a 300-digit number is quoted cut, not in full.
        Self { key: key.into(), value: shorten(&value.to_string()), problem: problem.into() }
    }

    /// Attaches the file the field was read from.
    pub fn in_file(self, path: &Path) -> Error {
        Error::Invalid { path: path.to_path_buf(), field: self }
    }
}

impl std::fmt::Display for FieldError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} = {}: {}", self.key, self.value, self.problem)
    }
}

/// Everything that can go wrong in prm-ddpg.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be read or written.
    #[error("{}: {action}: {source}", path.display())]
    Io {
        /// The file or directory concerned.
        path: PathBuf,
        /// What we tried to do (`cannot read`, `cannot create directory`, ...).
        action: &'static str,
        /// The operating system's reason.
        #[source]
        source: std::io::Error,
    },
    /// A file is not valid syntax for its format (TOML, YAML, PGM, ...).
    #[error("{}: {message}", path.display())]
    Parse {
        /// The file concerned.
        path: PathBuf,
        /// The parser's message, including the line where it has one.
        message: String,
    },
    /// A field holds a value that is out of range or inconsistent with another field.
    #[error("{}: {field}", path.display())]
    Invalid {
        /// The file concerned.
        path: PathBuf,
        /// The field and the problem.
        field: FieldError,
    },
    /// A checkpoint is missing, damaged or of another shape or version.
    #[error("{}: {message}", path.display())]
    Checkpoint {
        /// The checkpoint file or directory.
        path: PathBuf,
        /// What is wrong and what to do.
        message: String,
    },
    /// A request that cannot be served as given (bad command-line value, impossible query).
    #[error("{0}")]
    Usage(String),
    /// A numerical fault (NaN or infinity) stopped a computation.
    #[error("numerical fault: {0}")]
    Numerical(String),
    /// The user stopped the command (Ctrl-C, SIGTERM, SIGHUP) after it saved its work; the
    /// message says how to continue, and the process exits with `exit_code` (128 + signal).
    #[error("{message}")]
    Interrupted {
        /// Exit status: 130 for SIGINT, 143 for SIGTERM, 129 for SIGHUP.
        exit_code: u8,
        /// What was saved and how to continue.
        message: String,
    },
    /// A fault inside prm-ddpg itself, not in any input (a value that cannot be encoded, an
    /// invariant that does not hold). The message says what; please report it.
    #[error("internal error (please report it): {0}")]
    Internal(String),
}

impl Error {
    /// An I/O error on `path`.
    pub fn io(path: &Path, action: &'static str, source: std::io::Error) -> Self {
        Error::Io { path: path.to_path_buf(), action, source }
    }

    /// A syntax error in `path`.
    pub fn parse(path: &Path, message: impl Into<String>) -> Self {
        Error::Parse { path: path.to_path_buf(), message: message.into() }
    }

    /// A fault of prm-ddpg itself.
    pub fn internal(message: impl Into<String>) -> Self {
        Error::Internal(message.into())
    }

    /// A checkpoint problem in `path`.
    pub fn checkpoint(path: &Path, message: impl Into<String>) -> Self {
        Error::Checkpoint { path: path.to_path_buf(), message: message.into() }
    }
}

/// Most characters of a user's text quoted in a message: a 500 KB line is cut, not printed.
pub const MAX_QUOTED_CHARS: usize = 120;

/// `text` cut to [`MAX_QUOTED_CHARS`] characters, with how much was left out.
pub fn shorten(text: &str) -> String {
    match text.char_indices().nth(MAX_QUOTED_CHARS) {
        None => text.to_string(),
        Some((end, _)) => format!("{}... ({} more characters)", &text[..end], text[end..].chars().count()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Regression: errors printed huge numbers and 500 KB input lines in full.
    #[test]
    fn quoted_values_are_cut() {
        let e = FieldError::new("lidar.max_range", 1e300, "must be between 0.1 and 1000");
        assert!(e.to_string().len() < 300 && e.to_string().contains("more characters"), "{e}");
        let long = "x".repeat(500_000);
        let e = FieldError::new("map.train", &long, "no such map");
        assert!(e.to_string().len() < 300, "{} characters", e.to_string().len());
        assert_eq!(shorten("short"), "short");
    }
}
