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
pub mod spec;
pub mod split;
pub mod summary;
pub mod task_doc;

pub use config::{LabelConfig, PhysicsConfig, SkillMode};
pub use error::{PlanError, Result};
pub use farm_schemas::rng;
pub use outcome::SceneOutcome;
pub use spec::{GenSpec, Preset, SceneSource};
pub use summary::Summary;

/// Version of the data the generator makes; goes into every shard and manifest so data can be
/// traced. The same job spec under the same generator version gives the same labels, split
/// plan and shards, byte for byte. Any change of code that changes those bytes bumps it, in the
/// same commit as the golden digests it breaks (`tests/golden.rs`; ARCHITECTURE.md, "Pinned
/// outputs"). It is not the crate version: a release that changes no data keeps it.
///
/// History: `0.1.0` (the crate version, until 2026-12), `2` (the `kinematic` extraction model
/// as the default, table texture names spelled out, digests pinned), `3` (Rapier's contact
/// recycling off: contact points recomputed every step, `PhysicsConfig::contact_recycling`), `4`
/// (the load-share rule on by default for `kinematic`, `LabelConfig::load_share_margin` 0.15;
/// shards name the margin; the MuJoCo referee, whose disagreements mark labels borderline, on
/// elliptic friction cones and judging by the same rule).
pub const GENERATOR_VERSION: &str = "4";
