//! The dataset format as readers meet it, with no MuJoCo or Rapier behind it: the shard layout
//! (topics, metadata), whole-file integrity checks, a streaming shard reader that holds one
//! scenario decoded at a time, `manifest.json`, and
//! where a dataset lives (a directory or an object-store prefix). The worker writes this format; the trainer,
//! the coordinator and `farm inspect` read it.

pub mod atomic;
pub mod error;
pub mod integrity;
pub mod layout;
pub mod manifest;
pub mod reader;
pub mod store;

pub use atomic::AtomicFile;
pub use error::{io_is_environmental, DatasetError, Result};
pub use integrity::{sha256_file, sha256_hex};
pub use layout::{BLOCKS_TOPIC, METADATA_NAME, SCENARIO_TOPIC};
pub use manifest::{Manifest, ShardEntry, SplitEntry, FORMAT_VERSION, MANIFEST_NAME};
pub use reader::{read_shard, ShardFile, ShardSample, Step, ViewImages};
pub use store::{Location, Scheme, Store};
