//! Skill-specific sanity cases (5 directions × 3 frictions) with real Rapier extractions.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{block_index, labels, stack, tower};
use farm_schemas::Direction;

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
fn middle_block_of_a_full_layer_moves_little_along_its_axis_and_much_sideways() {
    // Five full layers; layer 2 runs along x (even layers do), so LF/RT pull it along its
    // long axis and FW/BK push it into its neighbours. Along the axis the block above one of
    // its ends moves a few millimetres (measured 2.0–6.8 mm; MuJoCo 3.5–7.4 mm on LF, the
    // extraction_models example): never beyond the borderline band's upper edge (2 × 5 mm).
    // Sideways it shoves its neighbours far beyond it.
    let patterns = [0b111; 5];
    let s = tower(&patterns);
    let target = block_index(&patterns, 2, 1);
    let l = &labels(&s, true)[target];
    let skill = l.skill.as_ref().unwrap();
    for d in [Direction::Lf, Direction::Rt] {
        let dl = skill.get(d).unwrap();
        assert!(
            dl.outcomes.iter().all(|o| o.max_displacement_m < 0.010),
            "{d:?}: {dl:?}"
        );
    }
    for d in [Direction::Fw, Direction::Bk] {
        let dl = skill.get(d).unwrap();
        assert!(
            dl.outcomes
                .iter()
                .all(|o| !o.safe && o.max_displacement_m >= 0.010),
            "{d:?}: {dl:?}"
        );
    }
    // Lifting it lifts the two layers above.
    assert_eq!(skill.get(Direction::Up).unwrap().continuous, 0.0);
}

/// Which frictions (low, medium, high) leave a pull of the middle block of `layer` safe.
fn safe_along(patterns: &[u8], layer: usize, direction: Direction) -> Vec<bool> {
    let s = tower(patterns);
    let target = block_index(patterns, layer, 1);
    let l = &labels(&s, true)[target];
    let dl = l.skill.as_ref().unwrap().get(direction).unwrap().clone();
    eprintln!("{dl:?}");
    dl.outcomes.iter().map(|o| o.safe).collect()
}

#[test]
fn heavily_loaded_middle_blocks_slide_out_along_their_axis_lightly_loaded_ones_drag() {
    // Under the whole tower: safe at every friction (0.12 mm measured), and on the table under
    // one layer (0.02–0.07 mm).
    assert_eq!(safe_along(&[0b111; 8], 0, Direction::Lf), [true; 3]);
    assert_eq!(safe_along(&[0b111; 2], 0, Direction::Rt), [true; 3]);
    // Under only the top layer, resting on the layers below: the top layer rides along at
    // every friction (192–250 mm), in MuJoCo too (163–276 mm; docs/physics.md). Until contact
    // recycling was turned off, stale contacts hid this (0.7–2.3 mm at µ ≤ 0.5).
    assert_eq!(safe_along(&[0b111; 8], 6, Direction::Rt), [false; 3]);
}

#[test]
fn top_block_of_a_stack_slides_off_without_striking_it() {
    let s = stack(3);
    let l = &labels(&s, true)[2];
    let skill = l.skill.as_ref().unwrap();
    for d in Direction::ALL {
        assert_eq!(
            skill.get(d).unwrap().continuous,
            1.0,
            "{d:?}: {:?}",
            skill.get(d)
        );
    }
}
