//! Errors at the program's edge: files, formats, user data.

use std::path::PathBuf;

/// Result with the plf-io [`IoError`].
pub type Result<T, E = IoError> = std::result::Result<T, E>;

/// What can go wrong reading or writing files; every variant names the file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum IoError {
    /// The operating system refused an operation on a file.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The system error.
        source: std::io::Error,
    },
    /// A file is not valid in its format; the message says where and why.
    #[error("{path}: {message}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong, and where in the file.
        message: String,
    },
    /// A required element or property is missing from a file.
    #[error("{path}: missing {what}")]
    Missing {
        /// The file.
        path: PathBuf,
        /// What is missing (for example "vertex properties nx, ny, nz (normals)").
        what: String,
    },
    /// An output path is refused before any work: it is an input, or an existing file that is
    /// not a regular file.
    #[error("{path}: refused as an output: {reason}")]
    Output {
        /// The output path as the user gave it.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// A size (of a file, or one a file or flag asks for) exceeds what this program allows.
    #[error("{path}: {reason}")]
    Limit {
        /// The file (or flag) the size comes from.
        path: PathBuf,
        /// The size, the limit and the estimate.
        reason: String,
    },
    /// The data read are invalid for the core (a zero normal, a NaN position, ...).
    #[error("{path}: {source}")]
    Data {
        /// The file.
        path: PathBuf,
        /// The core's error, naming the point.
        source: plf_core::Error,
    },
}

impl IoError {
    /// An [`IoError::Io`] for `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            source,
        }
    }

    /// An [`IoError::Format`] for `path`.
    pub fn format(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Self::Format {
            path: path.into(),
            message: message.into(),
        }
    }
}
