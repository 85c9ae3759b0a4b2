//! Tests of `world`.

use super::*;
use farm_schemas::{SceneId, SceneKey, SceneKind, JENGA_BLOCK_SIZE};

/// Three blocks stacked on the table: block `k` at height k.
pub(crate) fn stack3() -> Scene {
    let h = JENGA_BLOCK_SIZE[2];
    let blocks = (0..3)
        .map(|k| {
            farm_schemas::Block::new(
                JENGA_BLOCK_SIZE,
                [0.0, 0.0, h * (k as f64 + 0.5)],
                [1.0, 0.0, 0.0, 0.0],
            )
        })
        .collect();
    Scene {
        id: SceneId(0),
        key: SceneKey {
            kind: SceneKind::Tower,
            param: 3,
            ordinal: 0,
        },
        name: None,
        blocks,
    }
}

/// Friction of every touching manifold: (involves the target, coefficient).
fn manifold_frictions(sim: &SimWorld, target: usize) -> Vec<(bool, f32)> {
    let mine = sim.world.bodies[sim.bodies[target]].colliders().to_vec();
    sim.world
        .contact_pairs()
        .flat_map(|p| {
            let t = mine.contains(&p.collider1) || mine.contains(&p.collider2);
            p.manifolds()
                .iter()
                .filter(|m| !m.points.is_empty())
                .map(move |m| (t, m.data.friction))
                .collect::<Vec<_>>()
        })
        .collect()
}

#[test]
fn a_stack_presses_on_each_block_with_the_weight_above_it_and_a_held_block_stays_put() {
    let p = PhysicsConfig::default();
    let scene = stack3();
    let mut sim = SimWorld::build(&scene, &p);
    for _ in 0..p.steps_for(0.5) {
        sim.step();
    }
    let w = scene.blocks[2].mass_kg() * p.gravity_mps2;
    let (top, middle) = (sim.normal_force(1, 2), sim.normal_force(0, 1));
    assert!(
        (top / w - 1.0).abs() < 0.05,
        "{top} N on the top block's support, weight {w}"
    );
    assert!(
        (middle / (2.0 * w) - 1.0).abs() < 0.05,
        "{middle} N under two blocks"
    );
    assert_eq!(sim.normal_force(0, 2), 0.0, "blocks 0 and 2 do not touch");
    let before = sim.pose(1).translation;
    sim.remove(0);
    sim.hold(1);
    for _ in 0..p.steps_for(0.5) {
        sim.step();
    }
    let moved = (sim.pose(1).translation - before).length();
    assert!(
        moved < 1e-6,
        "the held block moved {moved} m with its support gone"
    );
    assert!((sim.normal_force(1, 2) / w - 1.0).abs() < 0.05);
}

/// A block turned a quarter about z: lying across the x axis.
const ACROSS: [f64; 4] = [
    std::f64::consts::FRAC_1_SQRT_2,
    0.0,
    0.0,
    std::f64::consts::FRAC_1_SQRT_2,
];

/// Two blocks across the x axis at `left` and `right`, a third along it resting on both:
/// block 2's support is split between blocks 0 and 1 (the load-share tests of both engines).
pub(crate) fn bridge(left: f64, right: f64) -> Scene {
    let h = JENGA_BLOCK_SIZE[2];
    let mut scene = stack3();
    scene.blocks = vec![
        farm_schemas::Block::new(JENGA_BLOCK_SIZE, [left, 0.0, h / 2.0], ACROSS),
        farm_schemas::Block::new(JENGA_BLOCK_SIZE, [right, 0.0, h / 2.0], ACROSS),
        farm_schemas::Block::new(JENGA_BLOCK_SIZE, [0.0, 0.0, 1.5 * h], [1.0, 0.0, 0.0, 0.0]),
    ];
    scene
}

/// The split both engines must give on [`bridge`]: centred (-25, +25 mm), each support
/// carries half and nothing else holds the top block up; off centre (-30, +10 mm), the
/// nearer support carries more (by the lever rule ~3/4 here; the contact patches are 25 mm
/// wide, so not exactly).
pub(crate) fn assert_bridge_split(centred: (f64, f64), off_centre: (f64, f64)) {
    let (a, b) = centred;
    assert!(
        (a - 0.5).abs() < 0.05 && (b - 0.5).abs() < 0.05,
        "{a} / {b}"
    );
    assert!(
        (a + b - 1.0).abs() < 1e-6,
        "{a} + {b}: nothing else holds the top block up"
    );
    let (a, b) = off_centre;
    assert!(
        b > 0.6 && a < 0.4 && (a + b - 1.0).abs() < 1e-6,
        "{a} / {b}"
    );
}

#[test]
fn a_block_bridging_two_supports_takes_its_share_from_each() {
    let p = PhysicsConfig::default();
    let h = JENGA_BLOCK_SIZE[2];
    let bridge = |left: f64, right: f64| {
        let mut sim = SimWorld::build(&bridge(left, right), &p);
        for _ in 0..p.steps_for(0.5) {
            sim.step();
        }
        (sim.support_share(2, 0), sim.support_share(2, 1), sim)
    };
    let (a, b, sim) = bridge(-0.025, 0.025);
    assert_eq!(
        sim.support_share(0, 2),
        0.0,
        "the top block is not below its support"
    );
    let (c, d, _) = bridge(-0.03, 0.01);
    assert_bridge_split((a, b), (c, d));
    // A stack's middle block rests on the bottom one alone.
    let mut sim = SimWorld::build(&stack3(), &p);
    for _ in 0..p.steps_for(0.5) {
        sim.step();
    }
    assert!((sim.support_share(1, 0) - 1.0).abs() < 1e-6);
    assert!(sim.support_share(0, 1) == 0.0 && sim.support_share(2, 0) == 0.0);
    // A block that tips off a low block onto the table leans on both: the table counts.
    let mut scene = stack3();
    scene.blocks = vec![
        farm_schemas::Block::new(JENGA_BLOCK_SIZE, [0.03, 0.0, h / 2.0], ACROSS),
        farm_schemas::Block::new(JENGA_BLOCK_SIZE, [0.0, 0.0, 1.5 * h], [1.0, 0.0, 0.0, 0.0]),
    ];
    let mut sim = SimWorld::build(&scene, &p);
    for _ in 0..p.steps_for(1.5) {
        sim.step();
    }
    let leaning = sim.support_share(1, 0);
    let tilt = sim.pose(1).rotation.to_scaled_axis().length();
    assert!(
        tilt > 0.1 && (0.1..0.9).contains(&leaning),
        "share {leaning} of a block leaning (tilt {tilt} rad) on the table and a block"
    );
}

#[test]
fn a_skewed_target_gives_its_own_contacts_its_friction_whichever_is_larger() {
    let p = PhysicsConfig::default();
    for (mu_t, mu_r) in [(0.525, 0.475), (0.475, 0.525)] {
        let mut sim = SimWorld::build(&stack3(), &p);
        sim.set_target_friction(1, mu_t, mu_r);
        for _ in 0..3 {
            sim.step();
        }
        let f = manifold_frictions(&sim, 1);
        // The middle block touches both others; the bottom one also touches the table
        // (a box pair may hold more than one manifold).
        assert!(f.iter().filter(|(t, _)| *t).count() >= 2, "{f:?}");
        assert!(f.iter().any(|(t, _)| !*t), "{f:?}");
        for (t, mu) in f {
            let want = if t { mu_t } else { mu_r };
            assert!(
                (f64::from(mu) - want).abs() < 1e-6,
                "{t}: {mu} against {want}"
            );
        }
    }
}
