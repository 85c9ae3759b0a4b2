//! The `gripper` extraction cases behind docs/physics.md: prints, per case and friction, the
//! largest displacement of any other block (m). Run: `cargo run --release -p farm-lab --example
//! extraction_cases`.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use farm_plan::{LabelConfig, PhysicsConfig};
use farm_schemas::rng::Stream;
use farm_schemas::{Block, Direction, Scene, SceneId, SceneKey, SceneKind, JENGA_BLOCK_SIZE};
use farm_worker::physics::{extract_and_measure, settle, SimWorld};
use farm_worker::scenes::jenga;

fn scene(kind: SceneKind, blocks: Vec<Block>) -> Scene {
    Scene {
        id: SceneId(0),
        key: SceneKey {
            kind,
            param: 0,
            ordinal: 0,
        },
        name: None,
        blocks,
    }
}

fn main() {
    let p = PhysicsConfig::default();
    // The `gripper` model, which docs/physics.md's "Skill-specific (extraction)" table measures
    // (the default has been `kinematic` since issue 18; examples/extraction_models.rs has all).
    let l = LabelConfig::for_model(farm_schemas::ExtractionModel::Gripper);
    let full = |layers: usize| {
        scene(
            SceneKind::Jenga,
            jenga::build(&vec![0b111; layers], 0, 0.0, &mut Stream::from_words(&[1])),
        )
    };
    let stack = scene(
        SceneKind::Tower,
        (0..3)
            .map(|k| {
                farm_schemas::Block::new(
                    JENGA_BLOCK_SIZE,
                    [0.0, 0.0, 0.015 * (k as f64 + 0.5)],
                    [1.0, 0.0, 0.0, 0.0],
                )
            })
            .collect(),
    );
    // (name, scene, target, direction, expected safe)
    let cases = [
        (
            "8 layers, middle of layer 6 (under the top layer), along axis",
            full(8),
            19,
            Direction::Rt,
            true,
        ),
        (
            "8 layers, middle of layer 0 (under 7 layers), along axis",
            full(8),
            1,
            Direction::Rt,
            true,
        ),
        (
            "2 layers, middle of layer 0, along axis",
            full(2),
            1,
            Direction::Rt,
            true,
        ),
        (
            "8 layers, edge of layer 0, UP",
            full(8),
            0,
            Direction::Up,
            false,
        ),
        (
            "8 layers, middle of layer 2, sideways",
            full(8),
            7,
            Direction::Fw,
            false,
        ),
        (
            "3 layers, middle of layer 1, sideways",
            full(3),
            4,
            Direction::Lf,
            false,
        ),
        (
            "3-block stack, top block, FW",
            stack.clone(),
            2,
            Direction::Fw,
            true,
        ),
        (
            "3-block stack, top block, LF",
            stack,
            2,
            Direction::Lf,
            true,
        ),
    ];
    println!(
        "{:<64} {:>8} {:>8} {:>8}  expected",
        "case", "µ=0.2", "µ=0.5", "µ=0.8"
    );
    for (name, s, target, dir, safe) in cases {
        let mut sim = SimWorld::build(&s, &p);
        settle(&mut sim, &p);
        print!("{name:<64}");
        for mu in l.extraction.frictions {
            let m = extract_and_measure(&sim, target, dir, mu, &p, &l).expect("no blow-up");
            print!(" {:>8.4}", m.max_displacement_m);
        }
        println!("  {}", if safe { "safe" } else { "unsafe" });
    }
}
