//! The lab crate's error type: a benchmark fails with the product crate's own error.

/// Errors from the product code a benchmark runs.
#[derive(Debug, thiserror::Error)]
pub enum LabError {
    /// Labelling, rendering or shard writing failed.
    #[error(transparent)]
    Worker(#[from] farm_worker::WorkerError),
    /// The coordinator failed.
    #[error(transparent)]
    Coordinator(#[from] farm_coordinator::CoordError),
    /// Talking to the coordinator failed.
    #[error(transparent)]
    Rpc(#[from] farm_rpc::RpcError),
    /// Reading or training failed.
    #[error(transparent)]
    Trainer(#[from] farm_trainer::TrainerError),
    /// Reading a dataset failed.
    #[error(transparent)]
    Dataset(#[from] farm_dataset::DatasetError),
    /// Planning failed.
    #[error(transparent)]
    Plan(#[from] farm_plan::PlanError),
    /// The model benchmark's tensors failed.
    #[error(transparent)]
    Model(#[from] candle_core::Error),
    /// A benchmark's own step failed (names it).
    #[error("{0}")]
    Other(String),
}

/// Result alias for the lab crate.
pub type Result<T> = std::result::Result<T, LabError>;
