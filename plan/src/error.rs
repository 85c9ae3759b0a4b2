//! The planning crate's error type.

/// Errors from specs, settings and planning.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PlanError {
    /// A job spec is invalid: names the spec (a file, `<request>`, `<command line>`) and key.
    #[error("{path}: {field}: {message}")]
    Spec {
        /// The spec file (or `<request>`, `<command line>`).
        path: String,
        /// The offending key, e.g. `shards.scenarios_per_shard`.
        field: String,
        /// What was expected.
        message: String,
    },
    /// A generation, labelling, render or split setting is out of range (names the setting).
    #[error("invalid setting {field}: {message}")]
    Config {
        /// The setting, e.g. `label.deletion.duration_s`.
        field: String,
        /// What was expected.
        message: String,
    },
}

impl PlanError {
    /// A job-spec error.
    pub fn spec(path: &str, field: &str, message: impl Into<String>) -> Self {
        PlanError::Spec {
            path: path.to_string(),
            field: field.to_string(),
            message: message.into(),
        }
    }

    /// A setting error.
    pub fn config(field: &str, message: impl Into<String>) -> Self {
        PlanError::Config {
            field: field.to_string(),
            message: message.into(),
        }
    }
}

/// Result alias for the planning crate.
pub type Result<T> = std::result::Result<T, PlanError>;
