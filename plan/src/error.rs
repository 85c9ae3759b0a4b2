//! The planning crate's error type.

/// Errors from specs, settings and planning.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PlanError {
    /// A generation, labelling, render or split setting is out of range (names the setting).
    #[error("invalid setting {field}: {message}")]
    Config {
        /// The setting, e.g. `label.agnostic_duration_s`.
        field: String,
        /// What was expected.
        message: String,
    },
}

impl PlanError {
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
