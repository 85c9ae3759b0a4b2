//! The farm worker: scene generation (Tower, Clutter, Jenga, explicit files), physics labels in
//! Rapier, rendering in MuJoCo, shard writing, and running the coordinator's task documents.
//! What a job *is* (specs, settings, split and shard planning, documents) is `farm-plan`.

pub mod ensemble;
pub mod error;
pub mod failpoint;
pub mod generate;
pub mod label;
mod mujoco;
pub mod perceived;
pub mod physics;
pub mod referee;
pub mod render;
pub mod run;
pub mod scenes;
pub mod shard;
pub mod task_run;

pub use error::{Result, WorkerError};
pub use label::{label_scene, label_source};
pub use run::run_scenes;
