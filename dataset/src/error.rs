//! The dataset crate's error type: every variant names the file at fault.

/// Errors from reading or writing shards and manifests.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// I/O on a file failed.
    #[error("{path}: {cause}")]
    Io {
        /// The file.
        path: String,
        /// The cause (in the message, not the chain: it would print twice).
        cause: std::io::Error,
    },
    /// The MCAP layer refused the data (truncated, corrupt, bad CRC...).
    #[error("{path}: not a readable MCAP shard: {message}")]
    Mcap {
        /// The shard.
        path: String,
        /// What is wrong.
        message: String,
    },
    /// A scenario message holds invalid values (names the field).
    #[error(transparent)]
    Schema(#[from] farm_schemas::SchemaError),
    /// A message did not decode or is inconsistent.
    #[error("{path}: {message}")]
    Content {
        /// The shard.
        path: String,
        /// What is wrong.
        message: String,
    },
    /// The file's SHA-256 is not the manifest's.
    #[error("{path}: sha256 {actual} does not match the manifest's {expected}")]
    Checksum {
        /// The shard.
        path: String,
        /// What the manifest says.
        expected: String,
        /// What the file hashes to.
        actual: String,
    },
    /// The directory has no manifest: generation did not complete.
    #[error("{dir}: no manifest.json: an unfinished dataset (generation did not complete)")]
    Unfinished {
        /// The dataset directory.
        dir: String,
    },
    /// An object-store request failed after the client's retries (network, throttling,
    /// credentials, a missing bucket): the store's fault, not the data's.
    #[error("{path}: object store: {message}")]
    Remote {
        /// The object.
        path: String,
        /// What the store or the client said.
        message: String,
    },
    /// A dataset location (path or URL) is malformed or its client cannot be configured.
    #[error("{location}: {message}")]
    Location {
        /// The location as given.
        location: String,
        /// What is wrong, and what was expected.
        message: String,
    },
    /// The manifest (or a request against it) is malformed.
    #[error("{path}: {message}")]
    Manifest {
        /// The manifest file (or the argument at fault).
        path: String,
        /// What is wrong.
        message: String,
    },
}

/// Result alias for the dataset crate.
pub type Result<T> = std::result::Result<T, DatasetError>;

pub(crate) fn io(path: &std::path::Path) -> impl Fn(std::io::Error) -> DatasetError + '_ {
    move |cause| DatasetError::Io {
        path: path.display().to_string(),
        cause,
    }
}

/// Disk full (ENOSPC), quota (EDQUOT), read-only file system (EROFS) or an I/O error (EIO): the
/// machine, not the task, is at fault — workers and the coordinator retry such a failure
/// without counting it toward quarantine.
pub fn io_is_environmental(e: &std::io::Error) -> bool {
    use std::io::ErrorKind as K;
    matches!(
        e.kind(),
        K::StorageFull | K::QuotaExceeded | K::ReadOnlyFilesystem
    ) || matches!(e.raw_os_error(), Some(5 | 28 | 30 | 122))
}
