//! The hand-built directional cases under every extraction model, in Rapier and in the MuJoCo
//! referee: prints the largest displacement of any other block (mm) per friction. Behind
//! docs/physics.md "Extraction models". Run:
//! `cargo run --release -p farm-lab --example extraction_models`.

use farm_plan::{LabelConfig, PhysicsConfig};
use farm_schemas::rng::Stream;
use farm_schemas::{Block, Direction, ExtractionModel, Scene, SceneId, SceneKey, SceneKind};
use farm_worker::physics::{extract_and_measure, settle, SimWorld};
use farm_worker::referee::{mjcf::Collider, Referee};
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
    let tower = |patterns: &[u8]| {
        scene(
            SceneKind::Jenga,
            jenga::build(patterns, 0, 0.0, &mut Stream::from_words(&[1])),
        )
    };
    let stack = |n: usize| {
        scene(
            SceneKind::Tower,
            (0..n)
                .map(|k| {
                    farm_schemas::Block::new(
                        farm_schemas::JENGA_BLOCK_SIZE,
                        [0.0, 0.0, 0.015 * (k as f64 + 0.5)],
                        [1.0, 0.0, 0.0, 0.0],
                    )
                })
                .collect(),
        )
    };
    let cases: Vec<(&str, Scene, usize, Direction)> = vec![
        (
            "full layer on one centred block, edge block along its axis",
            tower(&[0b010, 0b111, 0b101]),
            1,
            Direction::Fw,
        ),
        (
            "8 full layers, middle of layer 3, along its axis",
            tower(&[0b111; 8]),
            10,
            Direction::Fw,
        ),
        (
            "5 full layers, middle of layer 2, along its axis",
            tower(&[0b111; 5]),
            7,
            Direction::Lf,
        ),
        (
            "8 full layers, middle of layer 6 (under the top layer), along its axis",
            tower(&[0b111; 8]),
            19,
            Direction::Rt,
        ),
        (
            "2 full layers, middle of layer 0, along its axis",
            tower(&[0b111; 2]),
            1,
            Direction::Rt,
        ),
        (
            "8 full layers, middle of layer 3, sideways",
            tower(&[0b111; 8]),
            10,
            Direction::Rt,
        ),
        (
            "2-block stack, bottom block, sideways",
            stack(2),
            0,
            Direction::Rt,
        ),
        ("3-block stack, top block, UP", stack(3), 2, Direction::Up),
    ];
    let full = tower(&[0b111; 8]);
    match Referee::new(&full, &p) {
        Ok(_) => println!("referee: 8 full layers settle within the drift limit"),
        Err(e) => println!("referee: 8 full layers: {e:?}"),
    }
    for (name, s, target, dir) in &cases {
        println!("{name} ({dir:?})");
        let mut sim = SimWorld::build(s, &p);
        settle(&mut sim, &p);
        let settled = Scene {
            blocks: sim.blocks_at_current_pose(&s.blocks),
            ..s.clone()
        };
        // Both referee colliders side by side: boxes (before generator 7), then meshes.
        let mut referees = [Collider::Boxes, Collider::Meshes]
            .map(|c| Referee::with_collider(&settled, &p, c).ok());
        for model in ExtractionModel::ALL {
            let l = LabelConfig::for_model(model);
            print!("  {:<10}", model.as_str());
            for mu in l.extraction.frictions {
                let m = extract_and_measure(&sim, *target, *dir, mu, &p, &l);
                let [b, r] = referees.each_mut().map(|r| {
                    r.as_mut()
                        .and_then(|r| r.extract(*target, *dir, mu, &l, p.gravity_mps2))
                        .map_or(f64::NAN, |m| m.max_displacement_m * 1e3)
                });
                print!(
                    "  µ {mu}: rapier {:>7.2} mujoco boxes {:>7.2} meshes {:>7.2}",
                    m.map_or(f64::NAN, |m| m.max_displacement_m * 1e3),
                    b,
                    r
                );
            }
            println!();
        }
    }
}
