//! What identifies a scene: its newtype id, its kind, and the key it was generated from.

use serde::{Deserialize, Serialize};

/// The scene families of thesis §4.1, plus scenes given explicitly by the user.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SceneKind {
    /// 1–4 blocks stacked: the sanity set.
    Tower,
    /// 2–5 blocks dropped onto the table.
    Clutter,
    /// 5–8 layers of up to three blocks.
    Jenga,
    /// A scene read from a file.
    Explicit,
}

impl SceneKind {
    /// Lower-case name, as used in files and tables.
    pub fn as_str(self) -> &'static str {
        match self {
            SceneKind::Tower => "tower",
            SceneKind::Clutter => "clutter",
            SceneKind::Jenga => "jenga",
            SceneKind::Explicit => "explicit",
        }
    }

    /// Every kind, in the order jobs enumerate them.
    pub const ALL: [SceneKind; 4] = [
        SceneKind::Tower,
        SceneKind::Clutter,
        SceneKind::Jenga,
        SceneKind::Explicit,
    ];
}

impl std::fmt::Display for SceneKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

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
