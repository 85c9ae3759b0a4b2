//! The schemas crate's error type: every variant names the file or field at fault.

/// Errors raised while reading or validating scenes and labels.
#[derive(Debug, thiserror::Error)]
pub enum SchemaError {
    /// A file could not be read.
    #[error("cannot read {path}")]
    Io {
        /// The file.
        path: String,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The JSON did not parse or did not match the expected shape.
    #[error("{path}: {field}: {message}")]
    Parse {
        /// The file.
        path: String,
        /// The JSON path of the offending value, e.g. `scenes[0].blocks[2].size`.
        field: String,
        /// What was wrong and what was expected.
        message: String,
    },
    /// A value parsed but is not acceptable (negative size, NaN pose, ...).
    #[error("{path}: {field}: {message}")]
    Invalid {
        /// The file (or `<input>` for in-memory scenes).
        path: String,
        /// The JSON path of the offending value.
        field: String,
        /// What was wrong and what was expected.
        message: String,
    },
}

/// Result alias for the schemas crate.
pub type Result<T> = std::result::Result<T, SchemaError>;
