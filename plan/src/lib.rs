//! What a farm job is, with no physics and no renderer: the generation spec and its presets
//! (`spec`), physics and label settings (`config`), renderer settings (`render`), the
//! counter-based random streams (`rng`), scene outcomes and their statistics (`outcome`,
//! `summary`), split planning (`split`), shard plans and names (`dataset`), the manifest's
//! assembly (`manifest`) and the task and result documents (`task_doc`). The coordinator plans
//! jobs with this crate alone; `farm-worker` runs them.

pub mod config;
pub mod dataset;
pub mod error;
pub mod manifest;
pub mod outcome;
pub mod render;
pub mod rng;
pub mod spec;
pub mod split;
pub mod summary;
pub mod task_doc;

pub use config::{LabelConfig, PhysicsConfig, SkillMode};
pub use error::{PlanError, Result};
pub use outcome::SceneOutcome;
pub use spec::{GenSpec, Preset, SceneSource};
pub use summary::Summary;

/// Version of the generator and labeller; goes into every output so data can be traced.
pub const GENERATOR_VERSION: &str = env!("CARGO_PKG_VERSION");
