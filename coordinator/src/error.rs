//! The coordinator crate's error type.

/// Errors from job specs, job state and the state store.
#[derive(Debug, thiserror::Error)]
pub enum CoordError {
    /// The job spec is invalid (names the field).
    #[error("{path}: {field}: {message}")]
    Spec {
        /// The spec file (or `<request>`).
        path: String,
        /// The offending key, e.g. `shards.scenarios_per_shard`.
        field: String,
        /// What was expected.
        message: String,
    },
    /// A request names something that does not exist or is malformed (names the field).
    #[error("invalid request: {field}: {message}")]
    Request {
        /// The field.
        field: String,
        /// What is wrong.
        message: String,
    },
    /// The durable state could not be read or written.
    #[error("state store {path}: {message}")]
    Store {
        /// The database file.
        path: String,
        /// What failed.
        message: String,
    },
    /// Filesystem work on the job's output failed.
    #[error("{path}: {cause}")]
    Io {
        /// The file.
        path: String,
        /// The cause (in the message, not the chain: it would print twice).
        cause: std::io::Error,
    },
    /// A setting is out of range, or planning the dataset failed.
    #[error(transparent)]
    Plan(farm_plan::PlanError),
    /// Reading back a dataset artefact failed.
    #[error(transparent)]
    Dataset(#[from] farm_dataset::DatasetError),
    /// The server could not start (bind, TLS material).
    #[error("server: {0}")]
    Server(String),
    /// A coordinator limit is reached (running jobs, registered workers): try again later.
    #[error("busy: {0}")]
    Busy(String),
}

impl From<farm_plan::PlanError> for CoordError {
    /// A job-spec error stays a spec error (refused as bad input); the rest are plan errors.
    fn from(e: farm_plan::PlanError) -> Self {
        match e {
            farm_plan::PlanError::Spec {
                path,
                field,
                message,
            } => CoordError::Spec {
                path,
                field,
                message,
            },
            other => CoordError::Plan(other),
        }
    }
}

impl CoordError {
    pub(crate) fn request(field: &str, message: impl Into<String>) -> Self {
        CoordError::Request {
            field: field.into(),
            message: message.into(),
        }
    }

    pub(crate) fn io(path: &std::path::Path) -> impl Fn(std::io::Error) -> CoordError + '_ {
        move |cause| CoordError::Io {
            path: path.display().to_string(),
            cause,
        }
    }
}

/// Result alias for the coordinator crate.
pub type Result<T> = std::result::Result<T, CoordError>;
