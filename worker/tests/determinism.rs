//! A scene's labels depend only on (job seed, scene key): not on the other scenes in the run,
//! their order, or the thread count.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use farm_plan::{GenSpec, Preset, SceneOutcome, SkillMode};
use farm_schemas::{ScenarioLabel, SceneKind};
use farm_worker::run_scenes;

fn labels_by_key(
    spec: &GenSpec,
    threads: usize,
) -> Vec<(farm_schemas::SceneKey, Vec<ScenarioLabel>)> {
    let mut sources = spec.scenes();
    // Reverse the order: results must not depend on it either.
    sources.reverse();
    let mut out = Vec::new();
    run_scenes(spec, &sources, threads, |o| -> Result<(), ()> {
        if let SceneOutcome::Labelled {
            scene,
            mut scenarios,
            ..
        } = o
        {
            for s in &mut scenarios {
                s.scene = farm_schemas::SceneId(0);
            }
            out.push((scene.key, scenarios));
        }
        Ok(())
    })
    .unwrap();
    out.sort_by_key(|(k, _)| *k);
    out
}

#[test]
fn labels_do_not_depend_on_the_rest_of_the_run() {
    let mut alone = Preset::Smoke.spec();
    alone.seed = 11;
    alone.tower.scenes_per_param = 0;
    alone.clutter.scenes_per_param = 0;
    alone.jenga.params = vec![6];
    alone.jenga.scenes_per_param = 2;
    alone.label.extraction.skill_mode = SkillMode::AgnosticStable;
    alone.skill_scenes_per_param = Some(1);

    let mut crowded = alone.clone();
    crowded.tower.scenes_per_param = 3;
    crowded.clutter.scenes_per_param = 2;
    crowded.jenga.params = vec![5, 6, 7];

    let a = labels_by_key(&alone, 1);
    let b: Vec<_> = labels_by_key(&crowded, 2)
        .into_iter()
        .filter(|(k, _)| k.kind == SceneKind::Jenga && k.param == 6)
        .collect();
    assert_eq!(a.len(), 2);
    assert!(
        a[0].1.iter().any(|s| s.skill.is_some()),
        "skill labels were not computed"
    );
    assert_eq!(a, b);
}
