//! The trainer crate's error type.

/// Errors from reading a dataset for training.
#[derive(Debug, thiserror::Error)]
pub enum TrainerError {
    /// The dataset or one of its shards is unreadable, damaged or unfinished (names the file).
    #[error(transparent)]
    Dataset(#[from] farm_dataset::DatasetError),
    /// A loader setting or resume state is unusable (names the field).
    #[error("invalid {field}: {message}")]
    Config {
        /// The setting, e.g. `rank`.
        field: String,
        /// What was expected.
        message: String,
    },
    /// A shard holds a different number of scenarios than the manifest says.
    #[error("{path}: {found} scenarios, the manifest says {expected}")]
    Count {
        /// The shard.
        path: String,
        /// What the manifest says.
        expected: u64,
        /// What the shard holds.
        found: u64,
    },
    /// The tensor library refused an operation (shapes, devices, a checkpoint's contents).
    #[error("model: {0}")]
    Model(#[from] candle_core::Error),
    /// A run file (checkpoint, metrics, plot) could not be read or written.
    #[error("{path}: {cause}")]
    Io {
        /// The file.
        path: String,
        /// What went wrong.
        cause: std::io::Error,
    },
    /// A scenario a `--target p_safe` run learns from has no `p_safe` (names the shard and
    /// the scenario).
    #[error(
        "{at}: {what} has no p_safe; `--target p_safe` needs a dataset generated with the \
         label ensemble on ([labels.ensemble] rollouts > 0: every preset since generator 11, not \
         `--rollouts 0`), and scenes at least one of whose rollouts settled"
    )]
    NoPSafe {
        /// The scenario: shard, position and scene, e.g. `train/shard-00000.mcap #3 (scene-12,
        /// target 4)`.
        at: String,
        /// The label that lacks it, e.g. `the deletion label`.
        what: String,
    },
    /// The background prefetch thread stopped unexpectedly.
    #[error("prefetch thread stopped: {0}")]
    Prefetch(String),
}

impl TrainerError {
    pub(crate) fn io(path: &std::path::Path, cause: std::io::Error) -> Self {
        TrainerError::Io {
            path: path.display().to_string(),
            cause,
        }
    }

    pub(crate) fn config(field: &str, message: impl Into<String>) -> Self {
        TrainerError::Config {
            field: field.into(),
            message: message.into(),
        }
    }
}

/// Result alias for the trainer crate.
pub type Result<T> = std::result::Result<T, TrainerError>;
