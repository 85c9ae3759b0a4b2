//! What a farm job is, with no physics and no renderer: the job spec and its one resolution
//! (`job_spec`), the generation spec and its presets (`spec`), physics and label settings
//! (`config`), renderer settings (`render`), earlier generator versions and their upgrade
//! (`versions`), scene outcomes and their statistics (`outcome`, `summary`), split planning
//! (`split`), shard plans and names (`shard_plan`), shard and manifest metadata (`metadata`) and
//! the task and result documents (`task_doc`), and the evaluation suites with their results
//! documents (`suite`, `results`). The coordinator plans jobs with this crate
//! alone; `farm-worker` runs them.

pub mod config;
pub mod cost;
pub mod error;
pub mod job_spec;
pub mod metadata;
pub mod outcome;
pub mod render_config;
pub mod results;
pub mod shard_plan;
pub mod spec;
pub mod split;
pub mod suite;
pub mod summary;
pub mod task_doc;
pub mod versions;

pub use config::{LabelConfig, PhysicsConfig, SkillMode};
pub use error::{PlanError, Result};
pub use job_spec::{JobSpec, ResolvedSpec};
pub use outcome::SceneOutcome;
pub use spec::{GenSpec, Preset, SceneSource};
pub use summary::Summary;

/// Version of the data the generator makes; goes into every shard and manifest so data can be
/// traced. The same job spec under the same generator version gives the same labels, split
/// plan and shards, byte for byte. Any change of code that changes those bytes bumps it
/// (`versions::GeneratorVersion`, with its upgrade of older specs), in the same commit as the
/// golden digests it breaks (`tests/golden.rs`; ARCHITECTURE.md, "Pinned outputs"). It is not
/// the crate version: a release that changes no data keeps it.
pub const GENERATOR_VERSION: &str = versions::GeneratorVersion::CURRENT.as_str();
