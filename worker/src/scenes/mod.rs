//! Scene generators (thesis §4.1.2, design §3): Tower, Clutter and Jenga, deterministic from
//! (job seed, scene key), plus validation of explicit scenes from files.

pub mod clutter;
pub mod explicit;
pub mod jenga;
pub mod tower;

use farm_schemas::{RejectReason, Scene, SceneId, SceneKey, SceneKind};

use farm_plan::config::PhysicsConfig;
use farm_plan::spec::NoiseConfig;

/// Half side (m) of the table region scenes are generated in (the thesis' constant base plane).
/// The physics table is larger (see `PhysicsConfig::table_half_extent_m`).
pub const SCENE_AREA_HALF_M: f64 = 0.2;

/// Quaternion (w, x, y, z) of a rotation by `angle` about +z.
pub fn yaw_quaternion(angle: f64) -> [f64; 4] {
    let h = angle / 2.0;
    [h.cos(), 0.0, 0.0, h.sin()]
}

/// Hamilton product a ⊗ b of (w, x, y, z) quaternions.
pub fn quat_mul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    let [aw, ax, ay, az] = a;
    let [bw, bx, by, bz] = b;
    [
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ]
}

/// Generates the scene for `key`. Clutter runs physics (blocks are dropped), so it needs the
/// physics settings and can fail with a reason.
pub fn generate(
    seed: u64,
    id: SceneId,
    key: SceneKey,
    noise: &NoiseConfig,
    physics: &PhysicsConfig,
) -> Result<Scene, RejectReason> {
    let blocks = match key.kind {
        SceneKind::Tower => tower::generate(seed, key),
        SceneKind::Jenga => jenga::generate(seed, key, noise.jenga_position_jitter_m),
        SceneKind::Clutter => clutter::generate(seed, key, noise.clutter_size_jitter, physics)?,
        SceneKind::Explicit => Vec::new(),
    };
    Ok(Scene {
        id,
        key,
        name: None,
        blocks,
    })
}
