//! Whether the labeller's extraction verdicts are converged in its step and solver settings,
//! and how they depend on its contact model: each case is settled and extracted under the
//! default settings, under finer ones (more solver iterations, smaller steps) and under other
//! contact models (critically damped, 4× stiffer). Prints, per case, the largest displacement
//! of another block (mm) under each (NaN: that settle rejected the scene). Cases are
//! `SCENE/TARGET/DIRECTION/FRICTION` of the thesis-preset cut (as
//! `scripts/cross_check_classes.py` prints them), read one per line from stdin. Behind
//! docs/physics.md "A third engine on the disagreements". Run:
//! `cargo run -p farm-lab --example convergence -- SEED JENGA CLUTTER MODEL < CASES`.

use std::collections::HashMap;
use std::io::BufRead;

use farm_plan::config::PhysicsConfig;
use farm_plan::{Preset, SceneSource};
use farm_schemas::{Direction, ExtractionModel, Friction};
use farm_worker::physics::{extract_to_end, settle, SettleOutcome, SimWorld};
use farm_worker::scenes;

type Res<T> = Result<T, Box<dyn std::error::Error>>;

fn main() -> Res<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [seed, jenga, clutter, model] = &args[..] else {
        return Err("usage: SEED JENGA CLUTTER MODEL < CASES".into());
    };
    let mut spec = Preset::Thesis.spec();
    spec.seed = seed.parse()?;
    spec.tower.scenes_per_param = 0;
    spec.jenga.scenes_per_param = jenga.parse()?;
    spec.clutter.scenes_per_param = clutter.parse()?;
    spec.label.extraction.model = ExtractionModel::from_name(model).ok_or("unknown model")?;
    let base = spec.physics.clone();
    // (name, step s, solver iterations, contact stiffness factor, damping ratio): the default,
    // then finer in each and in both; then the contact model itself, which is a choice rather
    // than a resolution: critically damped contacts, and 4× stiffer ones (at a quarter step).
    let (dt, it, z) = (base.dt_s, base.solver_iterations, base.contact_damping);
    let variants: Vec<(&str, PhysicsConfig)> = [
        ("default", dt, it, 1.0, z),
        ("4x iterations", dt, it * 4, 1.0, z),
        ("dt/4", dt / 4.0, it, 1.0, z),
        ("dt/4, 4x iterations", dt / 4.0, it * 4, 1.0, z),
        ("damping ratio 1", dt, it, 1.0, 1.0),
        ("4x stiffer, dt/4", dt / 4.0, it, 4.0, z),
    ]
    .into_iter()
    .map(|(n, dt_s, solver_iterations, stiffer, contact_damping)| {
        (
            n,
            PhysicsConfig {
                dt_s,
                solver_iterations,
                contact_hz: base.contact_hz * stiffer,
                static_contact_hz: base.static_contact_hz * stiffer,
                contact_damping,
                ..base.clone()
            },
        )
    })
    .collect();
    println!(
        "case: {}",
        variants.iter().map(|v| v.0).collect::<Vec<_>>().join(" / ")
    );
    let all = spec.scenes();
    let mut settled: HashMap<(usize, usize), Option<SimWorld>> = HashMap::new();
    for line in std::io::stdin().lock().lines() {
        let case = line?;
        let parts: Vec<&str> = case.trim().split('/').collect();
        let [sid, target, dir, fr] = parts[..] else {
            return Err(format!("bad case {case}").into());
        };
        let (sid, target): (usize, usize) = (sid.parse()?, target.parse()?);
        let direction = Direction::ALL
            .into_iter()
            .find(|d| d.as_str().eq_ignore_ascii_case(dir))
            .ok_or("bad direction")?;
        let friction = Friction::ALL
            .into_iter()
            .find(|f| f.as_str() == fr)
            .ok_or("bad friction")?;
        let mu = spec.label.extraction.frictions[friction as usize];
        let Some(SceneSource::Generated(id, key)) = all.get(sid).cloned() else {
            return Err("no such scene".into());
        };
        let scene = scenes::generate(spec.seed, id, key, &spec.noise, &spec.physics)
            .map_err(|r| format!("{r:?}"))?;
        let mut row = Vec::new();
        for (v, (_, physics)) in variants.iter().enumerate() {
            // Settled under the same settings it is extracted under: a scene settled on soft
            // contacts and extracted on stiff ones starts with the stiff contacts pushing out
            // the soft ones' penetration.
            let sim = settled.entry((sid, v)).or_insert_with(|| {
                let mut sim = SimWorld::build(&scene, physics);
                matches!(settle(&mut sim, physics), SettleOutcome::Settled { .. }).then_some(sim)
            });
            let d = sim
                .as_ref()
                .and_then(|sim| extract_to_end(sim, target, direction, mu, physics, &spec.label))
                .map_or(f64::NAN, |(m, _)| m.max_displacement_m * 1e3);
            row.push(format!("{d:.2}"));
        }
        println!("{case}: {}", row.join(" / "));
    }
    Ok(())
}
