//! Scenes: an arrangement of cuboid blocks on a table whose top is the plane z = 0.

use serde::{Deserialize, Serialize};

use crate::ids::{SceneId, SceneKey};

/// Full extents (m) of a standard Jenga block: length × width × height lying flat.
pub const JENGA_BLOCK_SIZE: [f64; 3] = [0.075, 0.025, 0.015];

/// Density of the blocks (kg/m³): pine wood, which gives the standard ≈14 g Jenga block.
pub const BLOCK_DENSITY: f64 = 500.0;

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
    /// A block with the default mass (density × volume) and the labeller's default friction.
    pub fn new(size: [f64; 3], position: [f64; 3], quaternion: [f64; 4]) -> Self {
        Block {
            size,
            position,
            quaternion,
            mass: None,
            friction: None,
        }
    }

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
