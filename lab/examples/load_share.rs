//! How much of the load resting on a held target the target carries, per case: the quantity
//! class 2 of docs/physics.md turns on. Each case's scene is settled as the labeller settles it,
//! the target is held still at the case's friction as the `kinematic` model holds it, and after
//! 0.3 s the example prints, for the block resting on the target whose support the target
//! carries most of, the target's share of that block's support (`held_load_shares`: normal
//! force from the bodies below it, the table included), as `--load-share-margin` judges it. Cases are `SCENE/TARGET/DIRECTION/FRICTION` of the thesis-preset cut, one per line
//! on stdin. Run:
//! `cargo run -p farm-lab --example load_share -- SEED JENGA CLUTTER < CASES`.

use std::collections::HashMap;
use std::io::BufRead;

use farm_plan::{Preset, SceneSource};
use farm_schemas::Friction;
use farm_worker::physics::{held_load_shares, settle, SettleOutcome, SimWorld};
use farm_worker::scenes;

type Res<T> = Result<T, Box<dyn std::error::Error>>;

fn main() -> Res<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [seed, jenga, clutter] = &args[..] else {
        return Err("usage: SEED JENGA CLUTTER < CASES".into());
    };
    let mut spec = Preset::Thesis.spec();
    spec.seed = seed.parse()?;
    spec.tower.scenes_per_param = 0;
    spec.jenga.scenes_per_param = jenga.parse()?;
    spec.clutter.scenes_per_param = clutter.parse()?;
    let physics = spec.physics.clone();
    let all = spec.scenes();
    let mut settled: HashMap<usize, Option<SimWorld>> = HashMap::new();
    for line in std::io::stdin().lock().lines() {
        let case = line?;
        let parts: Vec<&str> = case.trim().split('/').collect();
        let [sid, target, _dir, fr] = parts[..] else {
            return Err(format!("bad case {case}").into());
        };
        let (sid, target): (usize, usize) = (sid.parse()?, target.parse()?);
        let friction = Friction::ALL
            .into_iter()
            .find(|f| f.as_str() == fr)
            .ok_or("bad friction")?;
        let mu = spec.label.extraction.frictions[friction as usize];
        let Some(SceneSource::Generated(id, key)) = all.get(sid).cloned() else {
            return Err("no such scene".into());
        };
        let sim = settled.entry(sid).or_insert_with(|| {
            let scene = scenes::generate(spec.seed, id, key, &spec.noise, &physics).ok()?;
            let mut sim = SimWorld::build(&scene, &physics);
            matches!(settle(&mut sim, &physics), SettleOutcome::Settled { .. }).then_some(sim)
        });
        let Some(sim) = sim.as_ref() else {
            println!("{case}: rejected");
            continue;
        };
        let shares = held_load_shares(sim, target, mu, &physics);
        match shares.iter().max_by(|a, b| a.1.total_cmp(&b.1)) {
            Some((j, share)) => println!("{case}: {share} (block {j})"),
            None => println!("{case}: nothing rests on the target"),
        }
    }
    Ok(())
}
