//! The simulation-based baseline against the labeller, on generated scenes: with true poses it
//! is the ground truth exactly; with every other block missed each target stands alone; the
//! noise draws are reproducible.

use farm_plan::{GenSpec, Preset, SceneOutcome, SceneSource};
use farm_schemas::{ScenarioLabel, SceneKind};
use farm_worker::perceived::{label_perceived, PerceptionNoise, Prediction};
use farm_worker::{label_scene, scenes};

/// The smoke preset's first scene of each kind with at most `max_blocks` blocks (directional
/// labels cost 15 extractions per target), with its ground truth.
fn scenes_with_truth(
    spec: &GenSpec,
    max_blocks: usize,
) -> Vec<(SceneSource, bool, Vec<ScenarioLabel>)> {
    let mut out = Vec::new();
    for kind in [SceneKind::Tower, SceneKind::Clutter, SceneKind::Jenga] {
        for source in spec.scenes() {
            let SceneSource::Generated(id, key) = source else {
                continue;
            };
            if key.kind != kind {
                continue;
            }
            let Ok(scene) = scenes::generate(spec.seed, id, key, &spec.noise, &spec.physics) else {
                continue;
            };
            // Jenga scenes are big: their deletions only.
            let skill = kind != SceneKind::Jenga;
            if skill && scene.blocks.len() > max_blocks {
                continue;
            }
            if let SceneOutcome::Labelled { scenarios, .. } =
                label_scene(&scene, &spec.physics, &spec.label, skill)
            {
                out.push((source, skill, scenarios));
                break;
            }
        }
    }
    out
}

fn smoke() -> GenSpec {
    let mut spec = Preset::Smoke.spec();
    spec.label.extraction.skill_mode = farm_plan::SkillMode::All;
    spec
}

#[test]
fn with_true_poses_the_simulator_gives_the_ground_truth_exactly() {
    let spec = smoke();
    let cases = scenes_with_truth(&spec, 4);
    assert_eq!(cases.len(), 3, "a tower, a clutter and a jenga scene");
    let mut compared = 0;
    for (source, skill, truth) in &cases {
        let targets: Vec<u32> = truth.iter().map(|l| l.target).collect();
        let got = label_perceived(
            &spec,
            source.id(),
            &targets,
            &PerceptionNoise::EXACT,
            *skill,
            0,
        )
        .unwrap();
        for (l, p) in truth.iter().zip(&got) {
            assert_eq!(
                p.stable, l.agnostic.stable,
                "scene {} target {}",
                l.scene.0, l.target
            );
            assert_eq!(p.skill, l.skill, "scene {} target {}", l.scene.0, l.target);
            compared += 1;
        }
    }
    assert!(compared >= 10, "{compared}");
}

#[test]
fn with_every_other_block_missed_each_target_stands_alone() {
    let spec = smoke();
    let (source, _, truth) = scenes_with_truth(&spec, 4).remove(0);
    let blind = PerceptionNoise {
        miss_probability: 1.0,
        ..PerceptionNoise::DEFAULT
    };
    let targets: Vec<u32> = truth.iter().map(|l| l.target).collect();
    let got = label_perceived(&spec, source.id(), &targets, &blind, true, 0).unwrap();
    for p in &got {
        assert!(p.stable, "nothing left to fall");
        let skill = p
            .skill
            .as_ref()
            .expect("a block alone on the table comes to rest");
        assert!(skill
            .directions
            .iter()
            .all(|d| d.outcomes.iter().all(|o| o.safe)));
    }
}

#[test]
fn noisy_predictions_are_reproducible_and_unknown_scenes_are_refused() {
    let spec = smoke();
    let (source, _, truth) = scenes_with_truth(&spec, 4).pop().unwrap();
    let targets: Vec<u32> = truth.iter().map(|l| l.target).collect();
    let noise = PerceptionNoise::sweep()[3];
    let a: Vec<Prediction> =
        label_perceived(&spec, source.id(), &targets, &noise, false, 5).unwrap();
    let b = label_perceived(&spec, source.id(), &targets, &noise, false, 5).unwrap();
    assert_eq!(a, b);
    let e = label_perceived(
        &spec,
        farm_schemas::SceneId(999_999),
        &targets,
        &noise,
        false,
        5,
    )
    .unwrap_err();
    assert!(e.to_string().contains("scene 999999"), "{e}");
    let e = label_perceived(&spec, source.id(), &[999], &noise, false, 5).unwrap_err();
    assert!(e.to_string().contains("target 999 of"), "{e}");
}
