//! Scene and label types shared by every farm crate: the data contract, defined once.
//!
//! Everything here is plain data with serde derives and validation; the dataset-format work maps
//! these one-to-one onto protobuf messages, so fields are flat, named in snake_case, use SI units
//! and avoid Rust-only shapes (no tuples, no untagged enums). The random streams every dataset
//! and every training order derive from live here too (`rng`): they are as much part of the
//! contract as the types.

pub mod convert;
pub mod error;
pub mod ids;
pub mod label;
pub mod pb;
pub mod rng;
pub mod scene;
pub mod scene_file;

pub use error::{Result, SchemaError};
pub use ids::{SceneId, SceneKey, SceneKind};
pub use label::{
    AgnosticLabel, CrossCheck, CrossCheckOutcome, Direction, DirectionLabel, ExtractionModel,
    ExtractionOutcome, Friction, RejectReason, ScenarioLabel, SkillLabels,
};
pub use scene::{Block, Scene, BLOCK_DENSITY, JENGA_BLOCK_SIZE};
pub use scene_file::{parse_scene_file, FileScene, SceneFile};

/// Version of the scene and label contract; bumped on any incompatible change.
pub const SCHEMA_VERSION: u32 = 1;
