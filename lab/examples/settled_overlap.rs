//! How deep the labeller's own settled scenes overlap: per scene type and parameter, the
//! deepest block–block overlap after settling, which the scene-file check must accept for a
//! dataset's scenes to be labelled again (docs/labels.md "Scene files").
//!
//! `cargo run --release -p farm-lab --example settled_overlap -- SCENES_PER_PARAM [SEED]`

use farm_plan::{Preset, SceneOutcome};
use farm_worker::label_source;
use farm_worker::scenes::explicit::deepest_overlap;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let n: u32 = args.first().and_then(|a| a.parse().ok()).unwrap_or(5);
    let seed: u64 = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(0);
    let mut spec = Preset::Thesis.spec();
    spec.seed = seed;
    spec.label.extraction.skill_mode = farm_plan::SkillMode::Off;
    for kind in [&mut spec.tower, &mut spec.clutter, &mut spec.jenga] {
        kind.scenes_per_param = n;
    }
    let mut worst: std::collections::BTreeMap<String, (f64, u64)> = Default::default();
    for source in spec.scenes() {
        let key = source.key();
        if let SceneOutcome::Labelled { scene, .. } = label_source(&spec, &source) {
            let d = deepest_overlap(&scene).map_or(0.0, |o| o.2);
            let slot = worst
                .entry(format!("{}{}", key.kind, key.param))
                .or_insert((0.0, 0));
            if d > slot.0 {
                *slot = (d, scene.id.0);
            }
        }
    }
    for (k, (d, id)) in worst {
        println!("{k:<10} deepest overlap {:.4} mm (scene {id})", d * 1e3);
    }
}
