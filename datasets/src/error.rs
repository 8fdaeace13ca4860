//! The one error type of the `datasets` crate: every variant names the file and, where it applies, the field.

use std::path::{Path, PathBuf};

/// What went wrong reading or writing a dataset file. `Display` is one line: `path: field: what`.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// The file could not be opened, read or written.
    #[error("{path}: {cause}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error (part of the message, not a separate `source`, so the error prints as one line).
        cause: std::io::Error,
    },
    /// The file was read but its content is wrong (bad shape, bad value, truncated, wrong bit depth, …).
    #[error("{path}: {field}: {msg}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The field, variable, line or image property that is wrong.
        field: String,
        /// What is wrong with it.
        msg: String,
    },
    /// Something the caller asked for does not exist (an object, a video, a frame).
    #[error("{path}: {what} not found{hint}")]
    NotFound {
        /// Where it was looked for.
        path: PathBuf,
        /// What was looked for.
        what: String,
        /// Extra advice (starts with a separator, may be empty).
        hint: String,
    },
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, DatasetError>;

impl DatasetError {
    /// An I/O error on `path`.
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        DatasetError::Io {
            path: path.to_path_buf(),
            cause: source,
        }
    }
    /// A content error on `path`, field `field`.
    pub fn invalid(path: &Path, field: impl Into<String>, msg: impl Into<String>) -> Self {
        DatasetError::Invalid {
            path: path.to_path_buf(),
            field: field.into(),
            msg: msg.into(),
        }
    }
    /// `what` was not found at `path`.
    pub fn not_found(path: &Path, what: impl Into<String>) -> Self {
        DatasetError::NotFound {
            path: path.to_path_buf(),
            what: what.into(),
            hint: String::new(),
        }
    }
    /// `what` was not found at `path`, with a hint on how to get it.
    pub fn not_found_hint(path: &Path, what: impl Into<String>, hint: impl Into<String>) -> Self {
        DatasetError::NotFound {
            path: path.to_path_buf(),
            what: what.into(),
            hint: format!(" ({})", hint.into()),
        }
    }
}

/// An error unless `path` is missing or a regular file: opening a FIFO blocks until a writer appears, and a device
/// or socket is no data file. (A missing file is left to the read, which names it.)
pub fn require_regular(path: &Path) -> Result<()> {
    match std::fs::metadata(path) {
        Ok(m) if m.is_dir() => Err(DatasetError::invalid(path, "file", "is a folder, not a file")),
        Ok(m) if !m.is_file() => Err(DatasetError::invalid(
            path,
            "file",
            "not a regular file (a FIFO, socket or device): reading it could block",
        )),
        _ => Ok(()),
    }
}

/// Reads a whole regular file, mapping the error to [`DatasetError::Io`].
pub(crate) fn read_bytes(path: &Path) -> Result<Vec<u8>> {
    require_regular(path)?;
    std::fs::read(path).map_err(|e| DatasetError::io(path, e))
}

/// Reads a whole regular text file, mapping the error to [`DatasetError::Io`].
pub(crate) fn read_text(path: &Path) -> Result<String> {
    require_regular(path)?;
    std::fs::read_to_string(path).map_err(|e| DatasetError::io(path, e))
}

/// Parses a JSON file into `T`, naming the file on error.
pub(crate) fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text = read_text(path)?;
    serde_json::from_str(&text).map_err(|e| DatasetError::invalid(path, format!("line {}", e.line()), e.to_string()))
}
