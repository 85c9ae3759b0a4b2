//! Explicit scenes from a scene file: parsed and checked field by field in `farm_schemas`, then
//! checked here for what needs geometry (blocks inside the table or inside each other).

use rapier3d::parry::query;
use rapier3d::parry::shape::Cuboid;
use rapier3d::prelude::Vector;

use farm_schemas::{parse_scene_file, Scene, SceneId, SceneKey, SceneKind, SchemaError};

use crate::error::{Result, WorkerError};
use crate::physics::world::{block_pose, local_corners};

/// Largest accepted overlap between two blocks, or between a block and the table (m): at least
/// twice what the labeller's own settled stacks carry through their soft contacts, so any scene
/// a dataset holds can be labelled again, and still small enough that the solver does not fire
/// a wrong pose apart (docs/physics.md "Settled overlap").
pub const MAX_PENETRATION_M: f64 = 0.002;

/// Reads, parses and checks a scene file. Scene `k` of the file gets id `first_id + k`.
pub fn load_scene_file(path: &std::path::Path, first_id: u64) -> Result<Vec<Scene>> {
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| SchemaError::Io {
        path: shown.clone(),
        source,
    })?;
    parse_scenes(&shown, &text, first_id)
}

/// Parses and checks scene-file text; `path` is used in messages.
pub fn parse_scenes(path: &str, text: &str, first_id: u64) -> Result<Vec<Scene>> {
    let file = parse_scene_file(path, text)?;
    let mut scenes = Vec::with_capacity(file.scenes.len());
    for (s, fs) in file.scenes.into_iter().enumerate() {
        let scene = Scene {
            id: SceneId(first_id + s as u64),
            key: SceneKey {
                kind: fs.kind.unwrap_or(SceneKind::Explicit),
                param: fs.blocks.len() as u32,
                ordinal: s as u32,
            },
            name: fs.name,
            blocks: fs.blocks,
        };
        check_geometry(path, s, &scene)?;
        scenes.push(scene);
    }
    Ok(scenes)
}

/// The deepest overlap between two of the scene's blocks: (block, block, depth in m); `None`
/// when no two blocks touch.
pub fn deepest_overlap(scene: &Scene) -> Option<(usize, usize, f64)> {
    let half = |s: [f64; 3]| Cuboid::new(Vector::new(s[0] as f32, s[1] as f32, s[2] as f32) * 0.5);
    let mut deepest: Option<(usize, usize, f64)> = None;
    for a in 0..scene.blocks.len() {
        for b in a + 1..scene.blocks.len() {
            let (ba, bb) = (&scene.blocks[a], &scene.blocks[b]);
            let contact = query::contact(
                &block_pose(ba),
                &half(ba.size),
                &block_pose(bb),
                &half(bb.size),
                0.0,
            );
            if let Ok(Some(c)) = contact {
                let depth = f64::from(-c.dist);
                if deepest.is_none_or(|d| depth > d.2) {
                    deepest = Some((a, b, depth));
                }
            }
        }
    }
    deepest
}

fn check_geometry(path: &str, s: usize, scene: &Scene) -> Result<()> {
    let geometry = |field: String, message: String| WorkerError::Geometry {
        path: path.to_string(),
        field,
        message,
    };
    for (b, block) in scene.blocks.iter().enumerate() {
        let pose = block_pose(block);
        let lowest = local_corners(block.size)
            .iter()
            .map(|c| f64::from(pose.transform_point(*c).z))
            .fold(f64::INFINITY, f64::min);
        if lowest < -MAX_PENETRATION_M {
            return Err(geometry(
                format!("scenes[{s}].blocks[{b}].position"),
                format!(
                    "block reaches {:.4} m below the table top (z = 0); expected it to rest on or above it",
                    -lowest
                ),
            ));
        }
    }
    if let Some((a, b, depth)) = deepest_overlap(scene).filter(|o| o.2 > MAX_PENETRATION_M) {
        return Err(geometry(
            format!("scenes[{s}].blocks[{a}] and scenes[{s}].blocks[{b}]"),
            format!(
                "blocks interpenetrate by {depth:.4} m at the start; expected at most {MAX_PENETRATION_M} m"
            ),
        ));
    }
    Ok(())
}
