//! The worker crate's error type.

use farm_schemas::SchemaError;

/// Errors from scene generation and labelling.
#[derive(Debug, thiserror::Error)]
pub enum WorkerError {
    /// A scene file or scene is malformed (names the field).
    #[error(transparent)]
    Schema(#[from] SchemaError),
    /// An explicit scene is physically impossible (names the blocks).
    #[error("{path}: {field}: {message}")]
    Geometry {
        /// The scene file.
        path: String,
        /// The JSON path of the offending scene or block.
        field: String,
        /// What is wrong.
        message: String,
    },
    /// A generation or labelling setting is out of range (names the setting).
    #[error("invalid setting {field}: {message}")]
    Config {
        /// The setting, e.g. `label.deletion.duration_s`.
        field: String,
        /// What was expected.
        message: String,
    },
    /// The OpenGL backend could not be started.
    #[error("render backend: {0}")]
    RenderBackend(String),
    /// MuJoCo could not build the scene.
    #[error("cannot build the scene in MuJoCo: {0}")]
    RenderModel(String),
    /// The simulation-based baseline was asked for a scene or target its job spec does not
    /// have, or that the labeller rejects: the dataset does not match the spec.
    #[error("scene {scene}: {message}")]
    Baseline {
        /// The scene.
        scene: u64,
        /// What does not match.
        message: String,
    },
    /// Writing or reading a shard failed.
    #[error(transparent)]
    Shard(#[from] farm_dataset::DatasetError),
    /// Writing output failed.
    #[error("cannot write {path}")]
    Io {
        /// The file.
        path: String,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
}

impl WorkerError {
    /// True for errors caused by the user's input (exit code 2), false for environment failures.
    pub fn is_input_error(&self) -> bool {
        !matches!(
            self,
            WorkerError::Io { .. }
                | WorkerError::Schema(SchemaError::Io { .. })
                | WorkerError::Shard(_)
                | WorkerError::RenderBackend(_)
                | WorkerError::RenderModel(_)
        )
    }

    /// True when the machine, not the task, is at fault: the disk is full, over quota,
    /// read-only or failing. Such a failure says nothing about the task, so the coordinator
    /// retries it without counting it toward quarantine.
    pub fn is_environmental(&self) -> bool {
        match self {
            WorkerError::Io { source, .. } => io_is_environmental(source),
            WorkerError::Shard(farm_dataset::DatasetError::Io { cause, .. }) => {
                io_is_environmental(cause)
            }
            // An upload the object store refused or never answered, after the client's own
            // retries: every task would fail alike until the store (or its credentials) is
            // fixed, so it must not quarantine them.
            WorkerError::Shard(
                farm_dataset::DatasetError::Remote { .. }
                | farm_dataset::DatasetError::Location { .. },
            ) => true,
            WorkerError::Schema(SchemaError::Io { source, .. }) => io_is_environmental(source),
            _ => false,
        }
    }

    pub(crate) fn config(field: &str, message: impl Into<String>) -> Self {
        WorkerError::Config {
            field: field.to_string(),
            message: message.into(),
        }
    }
}

impl From<farm_plan::PlanError> for WorkerError {
    fn from(e: farm_plan::PlanError) -> Self {
        let (field, message) = match e {
            farm_plan::PlanError::Config { field, message } => (field, message),
            farm_plan::PlanError::Spec {
                path,
                field,
                message,
            } => (format!("{path}: {field}"), message),
        };
        WorkerError::Config { field, message }
    }
}

/// Result alias for the worker crate.
pub type Result<T> = std::result::Result<T, WorkerError>;

use farm_dataset::io_is_environmental;
