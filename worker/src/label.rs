//! Labelling one scene: generate (or take) it, settle it once, then run every scenario's
//! deletion and, when asked, the 5 × 3 extractions on forks of the settled world; then, with
//! an ensemble, each label's `p_safe` (`crate::ensemble`).

use farm_schemas::{RejectReason, ScenarioLabel, Scene};

pub use crate::physics::judge::skill_labels;
use crate::physics::{delete_and_measure, settle, SettleOutcome, SimWorld};
use crate::scenes;
use farm_plan::config::{LabelConfig, PhysicsConfig, SkillMode};
use farm_plan::spec::{GenSpec, SceneSource};

use farm_plan::SceneOutcome;

/// Labels one scene of a job; a pure function of the spec and the source. Skill-specific labels
/// follow `spec.label.extraction.skill_mode` and `spec.skill_scenes_per_param`.
pub fn label_source(spec: &GenSpec, source: &SceneSource) -> SceneOutcome {
    let scene = match source {
        SceneSource::Generated(id, key) => {
            match scenes::generate(spec.seed, *id, *key, &spec.noise, &spec.physics) {
                Ok(s) => s,
                Err(reason) => {
                    return SceneOutcome::Rejected {
                        id: *id,
                        key: *key,
                        reason,
                    }
                }
            }
        }
        SceneSource::Explicit(s) => s.clone(),
    };
    let skill = spec.skill_selected(scene.key);
    let outcome = label_scene(&scene, &spec.physics, &spec.label, skill);
    let outcome =
        crate::ensemble::with_p_safe(outcome, &scene, spec.seed, &spec.physics, &spec.label);
    if spec.cross_check_selected(scene.key) {
        crate::referee::cross_check_outcome(outcome, &spec.physics, &spec.label)
    } else {
        outcome
    }
}

/// Settles `scene` and labels every scenario. `skill` turns on the directional labels (subject
/// to `label.extraction.skill_mode`).
pub fn label_scene(
    scene: &Scene,
    physics: &PhysicsConfig,
    label: &LabelConfig,
    skill: bool,
) -> SceneOutcome {
    let rejected = |reason| SceneOutcome::Rejected {
        id: scene.id,
        key: scene.key,
        reason,
    };
    let mut sim = SimWorld::build(scene, physics);
    if crate::failpoint::hit(crate::failpoint::Stage::Label, scene.id)
        == Some(crate::failpoint::Fault::BlowUp)
    {
        sim.launch(0, 1000.0);
    }
    let settle_steps = match settle(&mut sim, physics) {
        SettleOutcome::Settled { steps, .. } => steps,
        SettleOutcome::Rejected(reason) => return rejected(reason),
    };
    let mut scenarios = Vec::with_capacity(scene.blocks.len());
    for target in 0..scene.blocks.len() {
        let Some(agnostic) = delete_and_measure(&sim, target, physics, label) else {
            return rejected(RejectReason::PhysicsBlowUp);
        };
        let wanted = match label.extraction.skill_mode {
            SkillMode::Off => false,
            SkillMode::All => skill,
            SkillMode::AgnosticStable => skill && agnostic.stable,
        };
        let skill_labels = if wanted {
            match skill_labels(&sim, target, physics, label) {
                Some(s) => Some(s),
                None => return rejected(RejectReason::PhysicsBlowUp),
            }
        } else {
            None
        };
        scenarios.push(ScenarioLabel {
            scene: scene.id,
            key: scene.key,
            name: scene.name.clone(),
            target: target as u32,
            num_blocks: scene.blocks.len() as u32,
            agnostic,
            skill: skill_labels,
            extraction: label.extraction.model,
            cross_check: None,
        });
    }
    SceneOutcome::Labelled {
        scene: Scene {
            blocks: sim.blocks_at_current_pose(&scene.blocks),
            ..scene.clone()
        },
        settle_steps,
        scenarios,
    }
}
