//! Skill-specific sanity cases (5 directions × 3 frictions) with real Rapier extractions.

mod common;

use common::{block_index, labels, scene, tower};
use farm_schemas::{Direction, SceneKind, JENGA_BLOCK_SIZE};
use farm_worker::scenes::block;

fn stack(n: usize) -> farm_schemas::Scene {
    let h = JENGA_BLOCK_SIZE[2];
    let blocks = (0..n)
        .map(|k| {
            block(
                JENGA_BLOCK_SIZE,
                [0.0, 0.0, h * (k as f64 + 0.5)],
                [1.0, 0.0, 0.0, 0.0],
            )
        })
        .collect();
    scene(SceneKind::Tower, blocks)
}

#[test]
fn top_block_of_a_tower_is_safe_to_lift() {
    let s = stack(3);
    let l = &labels(&s, true)[2];
    let up = l.skill.as_ref().unwrap().get(Direction::Up).unwrap();
    assert!(up.outcomes.iter().all(|o| o.safe), "{up:?}");
    assert_eq!(up.continuous, 1.0);
}

#[test]
fn bottom_block_of_a_two_block_tower_is_unsafe_sideways() {
    let s = stack(2);
    let l = &labels(&s, true)[0];
    let skill = l.skill.as_ref().unwrap();
    for d in [Direction::Fw, Direction::Bk, Direction::Lf, Direction::Rt] {
        let dl = skill.get(d).unwrap();
        for o in &dl.outcomes {
            assert!(!o.safe, "{d:?} {o:?}");
            assert_eq!(o.effect, vec![1]);
        }
        assert_eq!(dl.continuous, 0.0);
    }
}

#[test]
fn middle_block_of_a_full_layer_slides_out_along_its_axis_only() {
    // Five full layers; layer 2 runs along x (even layers do), so LF/RT pull it along its
    // long axis and FW/BK push it into its neighbours.
    let patterns = [0b111; 5];
    let s = tower(&patterns);
    let target = block_index(&patterns, 2, 1);
    let l = &labels(&s, true)[target];
    let skill = l.skill.as_ref().unwrap();
    for d in [Direction::Lf, Direction::Rt] {
        let dl = skill.get(d).unwrap();
        assert!(dl.outcomes.iter().all(|o| o.safe), "{d:?}: {dl:?}");
    }
    for d in [Direction::Fw, Direction::Bk] {
        let dl = skill.get(d).unwrap();
        assert!(dl.outcomes.iter().all(|o| !o.safe), "{d:?}: {dl:?}");
    }
    // Lifting it lifts the two layers above.
    assert_eq!(skill.get(Direction::Up).unwrap().continuous, 0.0);
}
