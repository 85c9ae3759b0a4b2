//! Scenes: an arrangement of cuboid blocks on a table whose top is the plane z = 0.

use serde::{Deserialize, Serialize};

use crate::ids::{SceneId, SceneKey};

/// Full extents (m) of a standard Jenga block: length × width × height lying flat.
pub const JENGA_BLOCK_SIZE: [f64; 3] = [0.075, 0.025, 0.015];

/// Density of the blocks (kg/m³): pine wood, which gives the standard ≈14 g Jenga block.
pub const BLOCK_DENSITY: f64 = 500.0;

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

/// One rigid cuboid block.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Block {
    /// Full extents along the block's local x, y, z axes (m).
    pub size: [f64; 3],
    /// Centre position in the world frame (m).
    pub position: [f64; 3],
    /// Orientation as a unit quaternion (w, x, y, z).
    pub quaternion: [f64; 4],
    /// Mass (kg); `None` means [`BLOCK_DENSITY`] × volume.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mass: Option<f64>,
    /// Friction coefficient for this block; `None` means the labeller's setting.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub friction: Option<f64>,
}

impl Block {
    /// Volume (m³).
    pub fn volume(&self) -> f64 {
        self.size[0] * self.size[1] * self.size[2]
    }

    /// Mass (kg), explicit or from the default density.
    pub fn mass_kg(&self) -> f64 {
        self.mass.unwrap_or(BLOCK_DENSITY * self.volume())
    }
}

/// A scene: blocks plus where they came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    /// Position in the job's enumeration.
    pub id: SceneId,
    /// Kind, parameter and ordinal the scene was generated from.
    pub key: SceneKey,
    /// Name given in a scene file, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// The blocks; a scenario's `target` indexes this list.
    pub blocks: Vec<Block>,
}
