//! Whether the labeller's extraction verdicts are converged in its step and solver settings:
//! each case is settled as the labeller settles it, then extracted under the default settings
//! and under finer ones (more solver iterations, smaller steps). Prints, per case, the largest
//! displacement of another block (mm) under each. Cases are `SCENE/TARGET/DIRECTION/FRICTION`
//! of the thesis-preset cut (as `scripts/cross_check_classes.py` prints them), read one per
//! line from stdin. Behind docs/physics.md "A third engine on the disagreements". Run:
//! `cargo run -p farm-worker --example convergence -- SEED JENGA CLUTTER MODEL < CASES`.

use std::io::BufRead;

use farm_schemas::{Direction, ExtractionModel, Friction};
use farm_worker::config::PhysicsConfig;
use farm_worker::physics::{extract_to_end, settle, SettleOutcome, SimWorld};
use farm_worker::{scenes, Preset, SceneSource};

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
    spec.label.extraction = ExtractionModel::from_name(model).ok_or("unknown model")?;
    let base = spec.physics.clone();
    // (name, step s, solver iterations): the default, then finer in each and in both.
    let variants: Vec<(&str, PhysicsConfig)> = [
        ("default", base.dt_s, base.solver_iterations),
        ("4x iterations", base.dt_s, base.solver_iterations * 4),
        ("dt/4", base.dt_s / 4.0, base.solver_iterations),
        (
            "dt/4, 4x iterations",
            base.dt_s / 4.0,
            base.solver_iterations * 4,
        ),
    ]
    .into_iter()
    .map(|(n, dt_s, solver_iterations)| {
        (
            n,
            PhysicsConfig {
                dt_s,
                solver_iterations,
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
        let mu = spec.label.frictions[friction as usize];
        let Some(SceneSource::Generated(id, key)) = all.get(sid).cloned() else {
            return Err("no such scene".into());
        };
        let scene = scenes::generate(spec.seed, id, key, &spec.noise, &spec.physics)
            .map_err(|r| format!("{r:?}"))?;
        let mut sim = SimWorld::build(&scene, &spec.physics);
        let SettleOutcome::Settled { .. } = settle(&mut sim, &spec.physics) else {
            return Err("scene rejected".into());
        };
        let mut row = Vec::new();
        for (_, physics) in &variants {
            sim.retune(physics);
            let d = extract_to_end(&sim, target, direction, mu, physics, &spec.label)
                .map_or(f64::NAN, |(m, _)| m.max_displacement_m * 1e3);
            row.push(format!("{d:.2}"));
        }
        println!("{case}: {}", row.join(" / "));
    }
    Ok(())
}
