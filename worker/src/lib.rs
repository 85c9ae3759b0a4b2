//! The farm worker: scene generation (Tower, Clutter, Jenga, explicit files) and physics labels
//! in Rapier. Rendering and shard writing join it in later stages.

pub mod bench;
pub mod config;
pub mod error;
pub mod failpoint;
pub mod label;
pub mod physics;
pub mod rng;
pub mod run;
pub mod scenes;
pub mod spec;
pub mod summary;
pub mod task_doc;

pub use config::{LabelConfig, PhysicsConfig, SkillMode};
pub use error::{Result, WorkerError};
pub use label::{label_scene, label_source, SceneOutcome};
pub use run::run_scenes;
pub use spec::{GenSpec, Preset, SceneSource};
pub use summary::Summary;

/// Version of the generator and labeller; goes into every output so data can be traced.
pub const GENERATOR_VERSION: &str = env!("CARGO_PKG_VERSION");
pub mod dataset;
pub mod render;
pub mod shard;
pub mod split;
