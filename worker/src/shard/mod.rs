//! MCAP shards (design §6): one scenario per step of the timeline — `/scenario`
//! (`farm.v1.Scenario`), per view `/camK/rgb`, `/camK/depth`, `/camK/segmentation`
//! (`foxglove.RawImage`: rgb8, 32FC1 metres, mono8 instance ids) and `/blocks`
//! (`foxglove.SceneUpdate`) — zstd chunks, schemas embedded as FileDescriptorSets, the job spec
//! and versions in a metadata record, and no wall-clock time anywhere (same input, same bytes).

pub mod reader;
pub mod writer;

pub use reader::{read_shard, ShardSample};
pub use writer::{ShardInfo, ShardWriter};

/// Errors from writing or reading shards; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum ShardError {
    /// I/O on the shard failed.
    #[error("{path}: {source}")]
    Io {
        /// The shard.
        path: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The MCAP layer refused the data (truncated, corrupt, bad CRC...).
    #[error("{path}: not a readable MCAP shard: {message}")]
    Mcap {
        /// The shard.
        path: String,
        /// What the MCAP reader said.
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
}

/// Result alias for shards.
pub type Result<T> = std::result::Result<T, ShardError>;

/// Topic of the scenario messages.
pub const SCENARIO_TOPIC: &str = "/scenario";
/// Topic of the blocks as a 3D scene.
pub const BLOCKS_TOPIC: &str = "/blocks";
/// Metadata record holding the job spec and versions.
pub const METADATA_NAME: &str = "farm";
