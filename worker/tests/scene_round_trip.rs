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
    spec.label.skill_mode = SkillMode::All;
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
    let (mut compared, mut directional, mut borderline_flips) = (0, 0, 0);
    for ((scene, labels), again) in first.iter().zip(parsed) {
        let (_, relabelled) = labelled(&spec, &SceneSource::Explicit(again))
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
                assert_eq!(a.agnostic.effect, b.agnostic.effect, "{what}");
            }
            let (Some(sa), Some(sb)) = (&a.skill, &b.skill) else {
                assert_eq!(a.skill.is_some(), b.skill.is_some(), "{what}");
                continue;
            };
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
        compared > 40 && directional > 200,
        "{compared} / {directional}"
    );
    // Borderline flips stay rare: the band exists for them.
    assert!(
        borderline_flips * 20 <= compared + directional,
        "{borderline_flips} borderline labels flipped of {}",
        compared + directional
    );
    eprintln!(
        "{compared} deletion and {directional} directional labels compared, \
         {borderline_flips} borderline flips"
    );
}
