//! The documents a coordinator and its workers exchange (design §1): a task as leased, and
//! the results of the two kinds of task. Their protobuf form and its conversions are
//! `farm_rpc::wire`; running them is `farm_worker::task_run`. The coordinator's state store
//! keeps committed results as their JSON.

use farm_dataset::Location;
use serde::{Deserialize, Serialize};

use crate::outcome::SceneOutcome;
use crate::render_config::RenderConfig;
use crate::shard_plan::ShardTask;
use crate::spec::GenSpec;

/// A task as leased.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum TaskDoc {
    /// Phase 1: label scenes `first .. first + count` of the job.
    Label {
        /// The job's generation spec.
        generation: GenSpec,
        /// First scene index.
        first: u64,
        /// Number of scenes.
        count: u64,
    },
    /// Phase 2: render and write one shard.
    Shard {
        /// The job's generation spec (seed, and the metadata shards record).
        generation: GenSpec,
        /// Renderer settings.
        render: RenderConfig,
        /// Where to write the shard until the coordinator publishes it: a path on the shared
        /// volume, or an object URL (the worker stages the file locally and uploads it).
        tmp: Location,
        /// The scenarios.
        task: ShardTask,
    },
}

/// A phase-1 result: one record per scene of the range, in scene order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LabelResult {
    /// The outcomes.
    pub outcomes: Vec<SceneOutcome>,
}

/// A phase-2 result: what was written under the temporary name.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShardResult {
    /// File size.
    pub bytes: u64,
    /// Hex SHA-256.
    pub sha256: String,
    /// Scenarios written.
    pub scenarios: u64,
    /// Of which stable.
    pub positives: u64,
}

/// A task's result, of either kind, as it arrives with a completion.
#[derive(Debug, Clone, PartialEq)]
pub enum TaskResult {
    /// A phase-1 result.
    Label(LabelResult),
    /// A phase-2 result.
    Shard(ShardResult),
}
