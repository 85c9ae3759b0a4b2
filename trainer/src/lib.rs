//! The trainer's side of the farm: the streaming dataset reader ([`Loader`]) that turns a split
//! of MCAP shards into RGB-D-M tensors per view (thesis Fig. 3.1) with labels, shuffled per
//! epoch from a seed, partitioned across ranks, resumable mid-epoch, with bounded memory; and
//! the thesis' MVCNN ([`model`]) trained ([`train`]) and evaluated ([`eval`]) on candle.

pub mod batch;
pub mod bench;
pub mod error;
pub mod eval;
pub mod loader;
pub mod metrics;
pub mod model;
pub mod model_bench;
pub mod order;
pub mod plot;
pub mod rng;
pub mod run_dir;
pub mod tensor;
pub mod train;

pub use error::{Result, TrainerError};
pub use loader::{EpochIter, Loader, LoaderConfig, LoaderState};
pub use order::{EpochPlan, Partition, SampleRef};
pub use tensor::{Sample, ViewTensor, CHANNELS};
