//! The trainer's side of the farm: the streaming dataset reader ([`Loader`]) that turns a split
//! of MCAP shards into RGB-D-M tensors per view (thesis Fig. 3.1) with labels, shuffled per
//! epoch from a seed, partitioned across ranks, resumable mid-epoch, with bounded memory; and
//! the thesis' MVCNN ([`model`]) trained ([`train`]) and evaluated ([`eval`]) on candle.
//!
//! # Module layering
//!
//! The module graph has no cycle: a module may use only the modules its row lists, all in
//! lower layers; nothing uses a module of its own or a higher layer. Random streams are the
//! farm's one generator, `farm_schemas::rng`, shared with the worker.
//!
//! | layer | module | owns | may use |
//! |---|---|---|---|
//! | 0 | [`error`] | [`TrainerError`], [`Result`] | — |
//! | 0 | [`tensor`] | [`Sample`], [`ViewTensor`], RGB-D-M layout | — |
//! | 0 | [`geometry`] | the geometry-based baseline (support relations, balance, free paths) | — |
//! | 1 | [`device`] | the CPU or a checked CUDA GPU | `error` |
//! | 0 | [`kernels`] | the small model's CPU kernels (candle custom ops) | — |
//! | 1 | [`order`] | [`EpochPlan`], [`Partition`]: the epoch's order | `error`, `farm_schemas::rng` |
//! | 1 | [`bootstrap`] | the scene-resampled bootstrap, [`bootstrap::Interval`] | `farm_schemas::rng` |
//! | 1 | [`metrics`] | F1, Hamming, MSE, ECE, Brier, baselines, [`metrics::Report`], [`metrics::Calibration`] | `farm_schemas::rng` |
//! | 1 | [`task`] | the task vocabulary: [`task::Task`], [`task::TargetKind`], [`task::Variant`] | `error` |
//! | 1 | [`ops`] | max pooling with a true gradient, the losses | `error` |
//! | 2 | [`model`] | the MVCNN (re-exporting the vocabulary and the losses), initialisation | `error`, `kernels`, `ops`, `task`, `tensor`, `farm_schemas::rng` |
//! | 2 | [`loader`] | [`Loader`]: streaming a split | `error`, `order`, `tensor` |
//! | 2 | [`batch`] | targets, stacking, a batch's predictions | `error`, `model`, `tensor` |
//! | 3 | [`effect`] | the effect-mask head, its loss, pixel counts, the above-the-target baseline | `error`, `model`, `ops`, `tensor` |
//! | 3 | [`fit`] | the one training epoch: reading ahead (batches, and the next epoch's first window), [`fit::Schedule`], the time budget | `error`, `loader`, `tensor` |
//! | 4 | [`run`] | a run as data: [`run::Head`], [`run::ViewMode`], the one [`run::TrainConfig`] of every head, [`run::RunInfo`], [`run::EpochRow`], model selection, opening a split | `error`, `fit`, `loader`, `metrics`, `model` |
//! | 5 | [`run_dir`] | a run's files: names, atomic writes, `metrics.csv`, `config.json` | `error`, `model`, `run` |
//! | 6 | [`train`] | classification and continuous runs, [`train::Progress`] | `batch`, `error`, `fit`, `loader`, `metrics`, `model`, `run`, `run_dir`, `tensor` |
//! | 6 | [`eval`] | loading a run's best model, [`eval::Evaluation`] | `batch`, `error`, `geometry`, `metrics`, `model`, `run`, `run_dir`, `tensor` |
//! | 6 | [`effect_run`] | effect-mask runs: training, loading, [`effect_run::EffectEvaluation`] | `batch`, `effect`, `error`, `fit`, `loader`, `model`, `run`, `run_dir`, `tensor` |
//! | 1 | [`resize`] | [`resize::ViewFit`]: a sample's view count and size fitted to a batch | `error`, `tensor` |
//! | 1 | [`sample`] | the stratified sample of a split's scenarios (`--simulation-limit`) | `farm_schemas::rng` |
//! | 7 | [`suite`] | an evaluation suite's rows, intervals and tables from its evaluations | `bootstrap`, `eval`, `metrics`, `model`, `farm_plan::results` |
//!
//! `train` and `eval` are siblings: neither uses the other. For the paths the CLI and tests
//! use, `train` re-exports [`run::Head`], [`run::ViewMode`], [`run::TrainConfig`], [`run::RunInfo`] and
//! [`run::EpochRow`], and `eval` re-exports [`batch::predict_rows`]; each is defined once.

pub mod batch;
pub mod bootstrap;
pub mod device;
pub mod effect;
pub mod effect_run;
pub mod error;
pub mod eval;
pub mod fit;
pub mod geometry;
pub mod kernels;
pub mod loader;
pub mod metrics;
pub mod model;
pub mod ops;
pub mod order;
pub mod resize;
pub mod run;
pub mod run_dir;
pub mod sample;
pub mod suite;
pub mod task;
pub mod tensor;
pub mod train;

pub use error::{Result, TrainerError};
pub use loader::{EpochIter, Loader, LoaderConfig, LoaderState};
pub use order::{EpochPlan, Partition, SampleRef};
pub use tensor::{Sample, ViewTensor, CHANNELS};
