//! What became of one scene: the compact label record phase 1 sends to the coordinator.

use farm_schemas::{RejectReason, ScenarioLabel, Scene, SceneId, SceneKey};

/// What became of one scene (the compact label record phase 1 sends to the coordinator).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "outcome", rename_all = "snake_case")]
pub enum SceneOutcome {
    /// Settled and labelled.
    Labelled {
        /// The scene at its settled pose (what renderers draw).
        scene: Scene,
        /// Steps the settle took.
        settle_steps: usize,
        /// One label per block, in block order.
        scenarios: Vec<ScenarioLabel>,
    },
    /// Rejected, with the reason.
    Rejected {
        /// Scene id.
        id: SceneId,
        /// Scene key.
        key: SceneKey,
        /// Why.
        reason: RejectReason,
    },
}

impl SceneOutcome {
    /// The scene's id.
    pub fn id(&self) -> SceneId {
        match self {
            SceneOutcome::Labelled { scene, .. } => scene.id,
            SceneOutcome::Rejected { id, .. } => *id,
        }
    }

    /// The scene's key.
    pub fn key(&self) -> SceneKey {
        match self {
            SceneOutcome::Labelled { scene, .. } => scene.key,
            SceneOutcome::Rejected { key, .. } => *key,
        }
    }
}
