//! The trainer's side of the farm. Today: the streaming dataset reader ([`Loader`]) that turns
//! a split of MCAP shards into RGB-D-M tensors per view (thesis Fig. 3.1) with labels, shuffled
//! per epoch from a seed, partitioned across ranks, resumable mid-epoch, with bounded memory.

pub mod bench;
pub mod error;
pub mod loader;
pub mod order;
pub mod rng;
pub mod tensor;

pub use error::{Result, TrainerError};
pub use loader::{EpochIter, Loader, LoaderConfig, LoaderState};
pub use order::{EpochPlan, Partition, SampleRef};
pub use tensor::{Sample, ViewTensor, CHANNELS};
