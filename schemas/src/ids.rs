//! Newtype identifiers for scenes.

use serde::{Deserialize, Serialize};

use crate::scene::SceneKind;

/// Position of a scene in a job's enumeration (0-based). Used for ordering and sharding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(transparent)]
pub struct SceneId(pub u64);

impl std::fmt::Display for SceneId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "scene-{}", self.0)
    }
}

/// What a generated scene's random draws derive from, besides the job seed.
///
/// Keyed by kind, parameter and ordinal rather than by [`SceneId`] so that a scene is the same
/// whatever other scenes the job asks for: adding towers does not change the Jenga scenes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct SceneKey {
    /// Scene type.
    pub kind: SceneKind,
    /// Block count (Tower, Clutter) or layer count (Jenga); 0 for explicit scenes.
    pub param: u32,
    /// Index among scenes of the same kind and parameter.
    pub ordinal: u32,
}
