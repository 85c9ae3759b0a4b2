//! The Rapier-settled scenes of a thesis-preset cut, as JSON (one `Scene` per line, ids as in
//! `farm label`'s records), for engines outside the farm to start from the poses both the
//! labeller and the referee start from: `scripts/bullet_tiebreak.py` reads them. Scenes the
//! settle rejects are left out. Behind docs/physics.md "A third engine on the disagreements".
//! Run: `cargo run -p farm-lab --example settled_scenes -- OUT.jsonl SEED JENGA CLUTTER`
//! (the cut of `farm label --preset thesis --towers 0 --jenga JENGA --clutter CLUTTER`).

use std::io::Write;

use farm_plan::{Preset, SceneSource};
use farm_schemas::Scene;
use farm_worker::physics::{settle, SettleOutcome, SimWorld};
use farm_worker::scenes;

type Res<T> = Result<T, Box<dyn std::error::Error>>;

fn main() -> Res<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [out, seed, jenga, clutter] = &args[..] else {
        return Err("usage: OUT.jsonl SEED JENGA CLUTTER".into());
    };
    let mut spec = Preset::Thesis.spec();
    spec.seed = seed.parse()?;
    spec.tower.scenes_per_param = 0;
    spec.jenga.scenes_per_param = jenga.parse()?;
    spec.clutter.scenes_per_param = clutter.parse()?;
    let mut w = std::io::BufWriter::new(std::fs::File::create(out)?);
    let (mut kept, mut rejected) = (0, 0);
    for src in spec.scenes() {
        let SceneSource::Generated(id, key) = src else {
            continue;
        };
        let Ok(scene) = scenes::generate(spec.seed, id, key, &spec.noise, &spec.physics) else {
            rejected += 1;
            continue;
        };
        let mut sim = SimWorld::build(&scene, &spec.physics);
        let SettleOutcome::Settled { .. } = settle(&mut sim, &spec.physics) else {
            rejected += 1;
            continue;
        };
        let settled = Scene {
            blocks: sim.blocks_at_current_pose(&scene.blocks),
            ..scene
        };
        serde_json::to_writer(&mut w, &settled)?;
        writeln!(w)?;
        kept += 1;
    }
    w.flush()?;
    eprintln!("{kept} settled scenes written to {out} ({rejected} rejected)");
    Ok(())
}
