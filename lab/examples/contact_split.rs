//! How a block's weight is split among its supports in Rapier, at rest and once one support is
//! held still as the `kinematic` extraction model holds its target: the hypothesis behind
//! class 2 in docs/physics.md ("Class 2 in five blocks"). Reads a scene file, settles it as the
//! labeller does, and prints each support's share of the normal force on block TOP. Run:
//! `cargo run -p farm-lab --example contact_split -- SCENES.json TOP HELD SUPPORT…`
//! (`docs/cases/class2-five-blocks.json 4 3 1 2 3`).

use farm_plan::Preset;
use farm_worker::physics::{settle, SettleOutcome, SimWorld};
use farm_worker::scenes::explicit::load_scene_file;

type Res<T> = Result<T, Box<dyn std::error::Error>>;

fn main() -> Res<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 4 {
        return Err("usage: SCENES.json TOP HELD SUPPORT…".into());
    }
    let scene = load_scene_file(std::path::Path::new(&args[0]), 0)?
        .into_iter()
        .next()
        .ok_or("no scene in the file")?;
    let top: usize = args[1].parse()?;
    let held: usize = args[2].parse()?;
    let supports: Vec<usize> = args[3..]
        .iter()
        .map(|a| a.parse())
        .collect::<Result<_, _>>()?;
    let physics = Preset::Thesis.spec().physics;
    let mut sim = SimWorld::build(&scene, &physics);
    let SettleOutcome::Settled { .. } = settle(&mut sim, &physics) else {
        return Err("the settle rejected the scene".into());
    };
    let shares = |sim: &SimWorld| {
        let f: Vec<f64> = supports.iter().map(|&s| sim.normal_force(top, s)).collect();
        let total: f64 = f.iter().sum();
        let cells: Vec<String> = supports
            .iter()
            .zip(&f)
            .map(|(s, v)| format!("{s}: {:.3}", v / total.max(1e-12)))
            .collect();
        format!("{} (total {total:.4} N)", cells.join(", "))
    };
    let mut rest = sim.fork();
    rest.step();
    println!("at rest: {}", shares(&rest));
    let mut w = sim.fork();
    w.hold(held);
    for k in 1..=physics.steps_for(0.3) {
        w.step();
        if [1, 5, 24, 72].contains(&k) {
            println!("block {held} held, {k} steps: {}", shares(&w));
        }
    }
    Ok(())
}
