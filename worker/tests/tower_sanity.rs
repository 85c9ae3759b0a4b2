//! Thesis sanity set: in generated towers only the top block is removable.

use farm_plan::spec::KindSpec;
use farm_plan::{GenSpec, Preset, SceneOutcome};
use farm_worker::run_scenes;

#[test]
fn only_the_top_block_of_a_tower_is_removable() {
    let mut spec: GenSpec = Preset::Smoke.spec();
    spec.seed = 2026;
    spec.tower = KindSpec {
        params: vec![2, 3, 4],
        scenes_per_param: 180,
    };
    spec.clutter.scenes_per_param = 0;
    spec.jenga.scenes_per_param = 0;
    let sources = spec.scenes();
    assert_eq!(sources.len(), 540);

    let (mut towers, mut rejected, mut scenarios, mut correct) = (0, 0, 0, 0);
    run_scenes(&spec, &sources, 2, |o| -> Result<(), ()> {
        match o {
            SceneOutcome::Labelled { scenarios: s, .. } => {
                towers += 1;
                for l in &s {
                    // Blocks are generated bottom-up: the last one is the top.
                    let top = l.target + 1 == l.num_blocks;
                    scenarios += 1;
                    correct += usize::from(l.agnostic.stable == top);
                }
            }
            SceneOutcome::Rejected { .. } => rejected += 1,
        }
        Ok(())
    })
    .unwrap();
    let accuracy = correct as f64 / scenarios as f64;
    eprintln!(
        "{towers} towers ({rejected} rejected), {scenarios} scenarios, {:.2}% as expected",
        100.0 * accuracy
    );
    assert!(
        towers >= 500,
        "only {towers} towers settled ({rejected} rejected)"
    );
    assert!(
        accuracy >= 0.99,
        "only {:.2}% of scenarios labelled as expected",
        100.0 * accuracy
    );
}
