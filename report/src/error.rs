//! [`ReportError`]: the crate's one error type.

use std::path::PathBuf;

/// What can go wrong drawing or writing a report.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A file could not be written, or an image encoded.
    #[error("{path}: {source}")]
    Io {
        /// The file (or `<contact sheet>` / `<plot>` for an in-memory image).
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
}

impl ReportError {
    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        ReportError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// The crate's result.
pub type Result<T> = std::result::Result<T, ReportError>;
