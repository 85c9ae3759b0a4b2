//! The hand-built directional cases under each named extraction model, in Rapier (the
//! labeller) and in the MuJoCo referee, each asserted with its margin: a safe case at most half
//! the threshold, an unsafe one at least twice it (outside the borderline band).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{block_index, stack, tower};
use farm_schemas::{Direction, ExtractionModel, Scene};
use farm_worker::physics::{extract_and_measure, settle, SimWorld};
use farm_worker::referee::Referee;
use farm_worker::{LabelConfig, PhysicsConfig};

/// Largest displacement of another block (m) per friction, in (Rapier, MuJoCo).
fn measure(s: &Scene, target: usize, d: Direction, model: ExtractionModel) -> Vec<(f64, f64, f64)> {
    let p = PhysicsConfig::default();
    let l = LabelConfig {
        extraction: model,
        ..LabelConfig::default()
    };
    let mut sim = SimWorld::build(s, &p);
    settle(&mut sim, &p);
    let settled = Scene {
        blocks: sim.blocks_at_current_pose(&s.blocks),
        ..s.clone()
    };
    let mut referee = Referee::new(&settled, &p).expect("the referee reproduces the scene");
    l.frictions
        .iter()
        .map(|&mu| {
            let ours = extract_and_measure(&sim, target, d, mu, &p, &l).expect("no blow-up");
            let theirs = referee
                .extract(target, d, mu, &l, p.gravity_mps2)
                .expect("no blow-up");
            (mu, ours.max_displacement_m, theirs.max_displacement_m)
        })
        .collect()
}

const SAFE_MAX_M: f64 = 0.0025;
const UNSAFE_MIN_M: f64 = 0.010;

#[test]
fn every_model_lifts_the_top_block_safely_in_both_engines() {
    for model in ExtractionModel::ALL {
        for (mu, ours, theirs) in measure(&stack(3), 2, Direction::Up, model) {
            assert!(ours <= SAFE_MAX_M, "{model:?} µ {mu}: rapier {ours}");
            assert!(theirs <= SAFE_MAX_M, "{model:?} µ {mu}: mujoco {theirs}");
        }
    }
}

#[test]
fn every_model_disturbs_the_bottom_of_a_two_block_tower_pulled_sideways() {
    for model in ExtractionModel::ALL {
        for (mu, ours, theirs) in measure(&stack(2), 0, Direction::Rt, model) {
            assert!(ours >= UNSAFE_MIN_M, "{model:?} µ {mu}: rapier {ours}");
            assert!(theirs >= UNSAFE_MIN_M, "{model:?} µ {mu}: mujoco {theirs}");
        }
    }
}

#[test]
fn every_model_disturbs_a_loaded_middle_block_pushed_sideways() {
    // Layer 3 of 8 runs along y (odd layers do): RT pushes it into its neighbours.
    let patterns = [0b111; 8];
    let target = block_index(&patterns, 3, 1);
    for model in ExtractionModel::ALL {
        for (mu, ours, theirs) in measure(&tower(&patterns), target, Direction::Rt, model) {
            assert!(ours >= UNSAFE_MIN_M, "{model:?} µ {mu}: rapier {ours}");
            assert!(theirs >= UNSAFE_MIN_M, "{model:?} µ {mu}: mujoco {theirs}");
        }
    }
}

#[test]
fn gripper_and_pull_slide_a_loaded_middle_block_out_along_its_axis() {
    let patterns = [0b111; 8];
    let target = block_index(&patterns, 3, 1);
    for model in [ExtractionModel::Gripper, ExtractionModel::Pull] {
        let low = measure(&tower(&patterns), target, Direction::Fw, model)[0];
        assert_eq!(low.0, 0.2);
        assert!(low.1 <= SAFE_MAX_M, "{model:?}: rapier {}", low.1);
        // The referee agrees on the label (≤ 5 mm), inside the band (2.5–4.8 mm measured).
        assert!(low.2 <= 0.005, "{model:?}: mujoco {}", low.2);
    }
}

#[test]
fn a_kinematic_target_drags_the_loaded_layers_above_in_rapier_only() {
    // A known disagreement class of the default model (docs/physics.md): an infinite-mass
    // target pulled along its axis at µ ≥ 0.5 carries the 4 layers above with it in Rapier; in
    // MuJoCo, driven with infinite mass too, the layers above stay (≤ 3 mm measured). Our
    // reading, not measured: Rapier's rigid contacts put the layer's load on the one support
    // that cannot yield, MuJoCo's soft ones share it between the layer's three blocks.
    let patterns = [0b111; 8];
    let target = block_index(&patterns, 3, 1);
    let m = measure(
        &tower(&patterns),
        target,
        Direction::Fw,
        ExtractionModel::Kinematic,
    );
    assert!(m[1].1 >= UNSAFE_MIN_M, "µ 0.5: rapier {}", m[1].1);
    assert!(m[2].1 >= UNSAFE_MIN_M, "µ 0.8: rapier {}", m[2].1);
    assert!(m[1].2 <= 0.005 && m[2].2 <= 0.005, "mujoco {m:?}");
    // At µ 0.2 both engines slide it out.
    assert!(m[0].1 <= SAFE_MAX_M && m[0].2 <= SAFE_MAX_M, "{m:?}");
}

#[test]
fn the_edge_block_of_a_layer_on_one_centred_block() {
    // A full layer resting on a single centred block, a 2-block layer on top; the edge block
    // pulled along its long axis. The gripper keeps it level in Rapier; in MuJoCo the pulled
    // block tips and lifts the layer above (docs/physics.md, "disagreement classes"). Driven
    // as infinite mass at µ ≥ 0.5 it drags that layer in both engines.
    let patterns = [0b010, 0b111, 0b101];
    let target = block_index(&patterns, 1, 0);
    for (mu, ours, _) in measure(
        &tower(&patterns),
        target,
        Direction::Fw,
        ExtractionModel::Gripper,
    ) {
        assert!(ours <= SAFE_MAX_M, "gripper µ {mu}: rapier {ours}");
    }
    let pull = measure(
        &tower(&patterns),
        target,
        Direction::Fw,
        ExtractionModel::Pull,
    )[0];
    assert!(pull.2 >= UNSAFE_MIN_M, "pull µ 0.2: mujoco {}", pull.2);
    let kinematic = measure(
        &tower(&patterns),
        target,
        Direction::Fw,
        ExtractionModel::Kinematic,
    )[1];
    assert!(
        kinematic.1 >= UNSAFE_MIN_M,
        "kinematic µ 0.5: rapier {}",
        kinematic.1
    );
    assert!(
        kinematic.2 >= UNSAFE_MIN_M,
        "kinematic µ 0.5: mujoco {}",
        kinematic.2
    );
}

#[test]
fn the_referee_keeps_a_full_eight_layer_tower_within_a_millimetre() {
    let p = PhysicsConfig::default();
    let mut r = Referee::new(&tower(&[0b111; 8]), &p).expect("settles");
    assert!(
        r.settle_drift_m() <= 0.001,
        "settle drift {}",
        r.settle_drift_m()
    );
    // Deleting the top middle block of a full tower disturbs nothing.
    let top = block_index(&[0b111; 8], 7, 1);
    let m = r.delete(top, &LabelConfig::default()).expect("no blow-up");
    assert!(
        m.max_displacement_m <= SAFE_MAX_M,
        "{}",
        m.max_displacement_m
    );
}

/// A plank leaning at 21° (tan 0.38) from the top edge of a flat block down to the table.
fn leaning_plank() -> Scene {
    let [l, _, h] = farm_schemas::JENGA_BLOCK_SIZE;
    let s = 0.033; // contact with the flat block's edge, measured from the plank's high end
    let sin = h / (l - s);
    let (cos, theta) = ((1.0 - sin * sin).sqrt(), sin.asin());
    // The plank's high bottom corner, from the support edge (x = l/2, z = h) back along it.
    let hi = [l / 2.0 - s * cos, h + s * sin];
    let centre = [
        hi[0] + l / 2.0 * cos + h / 2.0 * sin,
        hi[1] - l / 2.0 * sin + h / 2.0 * cos,
    ];
    let flat = farm_worker::scenes::block(
        farm_schemas::JENGA_BLOCK_SIZE,
        [0.0, 0.0, h / 2.0],
        [1.0, 0.0, 0.0, 0.0],
    );
    let plank = farm_worker::scenes::block(
        farm_schemas::JENGA_BLOCK_SIZE,
        [centre[0], 0.0, centre[1]],
        [(theta / 2.0).cos(), 0.0, (theta / 2.0).sin(), 0.0],
    );
    common::scene(farm_schemas::SceneKind::Tower, vec![flat, plank])
}

#[test]
fn the_referee_judges_extractions_only_at_frictions_where_the_untouched_scene_rests() {
    // The null experiment: a plank leaning at 21° rests at µ 0.5 and 0.8 (measured 1.4 and 1.5
    // mm of creep in 2.5 s) and slides at 0.2 (20 mm), so extractions at µ 0.2 are not
    // comparable there; a full tower rests at every µ.
    let p = PhysicsConfig::default();
    let l = LabelConfig::default();
    let mut plank = Referee::new(&leaning_plank(), &p).expect("the plank settles at µ 0.5");
    let rest: Vec<f64> = l
        .frictions
        .iter()
        .map(|&mu| plank.rest(mu, &l).expect("no blow-up"))
        .collect();
    assert!(rest[0] >= 0.01, "the plank slides at µ 0.2: {rest:?}");
    assert!(rest[1] <= 0.002 && rest[2] <= 0.002, "{rest:?}");
    assert_eq!(
        l.frictions.map(|mu| plank.quiet_at(mu, &l)),
        [false, true, true]
    );
    let mut full = Referee::new(&tower(&[0b111; 8]), &p).expect("settles");
    assert!(l.frictions.iter().all(|&mu| full.quiet_at(mu, &l)));
}
