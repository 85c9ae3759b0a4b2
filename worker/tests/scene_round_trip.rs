//! Any scene a dataset holds, at its settled pose, written back as a scene file is accepted by
//! the scene-file checks and labelled again the same way (issue: the interpenetration check
//! refused the labeller's own settled stacks by the contact softness).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use farm_plan::config::SkillMode;
use farm_plan::{Preset, SceneOutcome, SceneSource};
use farm_schemas::{FileScene, ScenarioLabel, Scene, SceneFile};
use farm_worker::label_source;
use farm_worker::scenes::explicit::{deepest_overlap, parse_scenes, MAX_PENETRATION_M};

fn labelled(
    spec: &farm_plan::GenSpec,
    source: &SceneSource,
) -> Option<(Scene, Vec<ScenarioLabel>)> {
    match label_source(spec, source) {
        SceneOutcome::Labelled {
            scene, scenarios, ..
        } => Some((scene, scenarios)),
        SceneOutcome::Rejected { .. } => None,
    }
}

#[test]
fn settled_scenes_round_trip_through_a_scene_file_with_the_same_labels() {
    // The heaviest stacks of each kind (full 8-layer towers load their bottom contacts most),
    // directional labels on the Jenga scenes.
    let mut spec = Preset::Demo.spec();
    spec.tower.params = vec![4];
    spec.tower.scenes_per_param = 2;
    spec.clutter.params = vec![5];
    spec.clutter.scenes_per_param = 2;
    spec.jenga.params = vec![5, 8];
    spec.jenga.scenes_per_param = 2;
    spec.label.extraction.skill_mode = SkillMode::All;
    spec.skill_scenes_per_param = Some(1);
    let first: Vec<(Scene, Vec<ScenarioLabel>)> = spec
        .scenes()
        .iter()
        .filter_map(|s| labelled(&spec, s))
        .collect();
    assert!(first.len() >= 7, "{} scenes labelled", first.len());
    // The check's tolerance keeps a margin over what settling itself leaves.
    for (scene, _) in &first {
        let deepest = deepest_overlap(scene).map_or(0.0, |o| o.2);
        assert!(
            deepest <= MAX_PENETRATION_M / 2.0,
            "scene {}: settled blocks overlap by {deepest} m",
            scene.id.0
        );
    }
    let file = SceneFile {
        scenes: first
            .iter()
            .map(|(s, _)| FileScene {
                name: Some(format!("scene-{}", s.id.0)),
                kind: Some(s.key.kind),
                blocks: s.blocks.clone(),
            })
            .collect(),
    };
    let text = serde_json::to_string(&file).unwrap();
    let parsed = parse_scenes("settled.json", &text, 0).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(parsed.len(), first.len());
    let (mut compared, mut directional, mut borderline_flips, mut effect_changes) = (0, 0, 0, 0);
    // A file's scenes are numbered by their place in it: relabel every one with directions.
    let every = farm_plan::GenSpec {
        skill_scenes_per_param: None,
        ..spec.clone()
    };
    for ((scene, labels), again) in first.iter().zip(parsed) {
        let (_, relabelled) = labelled(&every, &SceneSource::Explicit(again))
            .unwrap_or_else(|| panic!("scene {} rejected on relabelling", scene.id.0));
        assert_eq!(relabelled.len(), labels.len());
        for (a, b) in labels.iter().zip(&relabelled) {
            let what = format!("scene {} target {}", scene.id.0, a.target);
            compared += 1;
            // Re-settling moves the blocks by micrometres; a label near its threshold (its
            // `borderline` flag) may flip, any other must not.
            if a.agnostic.borderline || b.agnostic.borderline {
                borderline_flips += usize::from(a.agnostic.stable != b.agnostic.stable);
            } else {
                assert_eq!(a.agnostic.stable, b.agnostic.stable, "{what}");
            }
            // Which blocks count as moved is judged block by block against the same threshold:
            // a block near it may join or leave the effect set of an unstable deletion.
            if a.agnostic.effect != b.agnostic.effect {
                assert!(!a.agnostic.stable || !b.agnostic.stable, "{what}");
                effect_changes += 1;
            }
            let Some(sa) = &a.skill else {
                continue;
            };
            let sb = b
                .skill
                .as_ref()
                .unwrap_or_else(|| panic!("{what}: no directions"));
            for (da, db) in sa.directions.iter().zip(&sb.directions) {
                for (oa, ob) in da.outcomes.iter().zip(&db.outcomes) {
                    directional += 1;
                    if oa.borderline || ob.borderline {
                        borderline_flips += usize::from(oa.safe != ob.safe);
                        continue;
                    }
                    assert_eq!(
                        oa.safe, ob.safe,
                        "{what} {:?} {:?}: {} m vs {} m",
                        da.direction, oa.friction, oa.max_displacement_m, ob.max_displacement_m
                    );
                }
            }
        }
    }
    assert!(
        compared > 40 && directional > 150,
        "{compared} / {directional}"
    );
    // Borderline flips and changed effect sets stay rare.
    assert!(
        borderline_flips * 20 <= compared + directional,
        "{borderline_flips} borderline labels flipped of {}",
        compared + directional
    );
    assert!(
        effect_changes * 10 <= compared,
        "{effect_changes} of {compared} effect sets changed"
    );
    eprintln!(
        "{compared} deletion and {directional} directional labels compared, \
         {borderline_flips} borderline flips, {effect_changes} effect sets changed"
    );
}
