//! Helpers shared by the worker's physics tests.
#![allow(clippy::unwrap_used, clippy::expect_used)]
#![allow(dead_code)]

use farm_plan::{LabelConfig, PhysicsConfig, SceneOutcome, SkillMode};
use farm_schemas::rng::Stream;
use farm_schemas::{AgnosticLabel, Block, Scene, SceneId, SceneKey, SceneKind};
use farm_worker::label_scene;
use farm_worker::scenes::jenga;

/// A hand-built Jenga tower from layer masks (bit 1 = centre slot), bottom first.
pub fn tower(patterns: &[u8]) -> Scene {
    scene(
        SceneKind::Jenga,
        jenga::build(patterns, 0, 0.0, &mut Stream::from_words(&[0])),
    )
}

pub fn scene(kind: SceneKind, blocks: Vec<Block>) -> Scene {
    Scene {
        id: SceneId(0),
        key: SceneKey {
            kind,
            param: blocks.len() as u32,
            ordinal: 0,
        },
        name: None,
        blocks,
    }
}

/// Index of the block in `slot` of `layer` in a tower built by [`tower`].
pub fn block_index(patterns: &[u8], layer: usize, slot: u8) -> usize {
    let before: u32 = patterns[..layer].iter().map(|m| m.count_ones()).sum();
    let within = (0..slot)
        .filter(|s| patterns[layer] & (1 << s) != 0)
        .count() as u32;
    assert!(
        patterns[layer] & (1 << slot) != 0,
        "slot {slot} of layer {layer} is empty"
    );
    (before + within) as usize
}

/// Labels every scenario; `skill` turns on the 5 × 3 extractions. Under the `gripper` model:
/// these are its sanity cases (worker/tests/extraction_models.rs covers every model).
pub fn labels(scene: &Scene, skill: bool) -> Vec<farm_schemas::ScenarioLabel> {
    let mut label = LabelConfig::for_model(farm_schemas::ExtractionModel::Gripper);
    if skill {
        label.extraction.skill_mode = SkillMode::All;
    }
    match label_scene(scene, &PhysicsConfig::default(), &label, skill) {
        SceneOutcome::Labelled { scenarios, .. } => scenarios,
        SceneOutcome::Rejected { reason, .. } => panic!("scene rejected: {reason:?}"),
    }
}

/// The deciding magnitude in units of its threshold: > 1 means unstable.
pub fn severity(a: &AgnosticLabel) -> f64 {
    LabelConfig::default().deletion_severity(a.max_corner_displacement_m, a.peak_dv_mps)
}

/// A stack of `n` Jenga blocks lying flat on top of each other, all along x.
pub fn stack(n: usize) -> Scene {
    let h = farm_schemas::JENGA_BLOCK_SIZE[2];
    let blocks = (0..n)
        .map(|k| {
            farm_schemas::Block::new(
                farm_schemas::JENGA_BLOCK_SIZE,
                [0.0, 0.0, h * (k as f64 + 0.5)],
                [1.0, 0.0, 0.0, 0.0],
            )
        })
        .collect();
    scene(SceneKind::Tower, blocks)
}
