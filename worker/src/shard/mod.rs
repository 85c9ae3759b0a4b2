//! Writing MCAP shards in the layout `farm_dataset::layout` defines (design §6); reading them is
//! `farm_dataset`'s, which has no MuJoCo behind it.

pub mod writer;

use farm_dataset::DatasetError as ShardError;
pub use writer::{ShardInfo, ShardWriter};

/// Result alias for shards.
pub type Result<T> = std::result::Result<T, ShardError>;
