//! Hand-built Jenga deletion cases: each asserts the label and a 3× margin from the threshold.

mod common;

use common::{block_index, labels, severity, tower};

const FULL: u8 = 0b111;

/// Deletes the block at (layer, slot) and returns (stable, severity).
fn delete(patterns: &[u8], layer: usize, slot: u8) -> (bool, f64) {
    let scene = tower(patterns);
    let target = block_index(patterns, layer, slot);
    let l = &labels(&scene, false)[target];
    (l.agnostic.stable, severity(&l.agnostic))
}

fn assert_stable(patterns: &[u8], layer: usize, slot: u8) {
    let (stable, sev) = delete(patterns, layer, slot);
    assert!(stable, "expected stable, severity {sev:.3}");
    assert!(
        sev <= 1.0 / 3.0,
        "stable but within 3x of the threshold: severity {sev:.3}"
    );
}

fn assert_unstable(patterns: &[u8], layer: usize, slot: u8) {
    let (stable, sev) = delete(patterns, layer, slot);
    assert!(!stable, "expected unstable, severity {sev:.3}");
    assert!(
        sev >= 3.0,
        "unstable but within 3x of the threshold: severity {sev:.3}"
    );
}

#[test]
fn middle_of_a_full_layer_is_stable() {
    assert_stable(&[FULL; 8], 3, 1);
}

#[test]
fn edge_of_a_full_layer_is_stable() {
    assert_stable(&[FULL; 8], 3, 0);
    assert_stable(&[FULL; 6], 1, 2);
}

#[test]
fn middle_of_the_bottom_layer_is_stable() {
    assert_stable(&[FULL; 5], 0, 1);
}

#[test]
fn top_blocks_are_always_removable() {
    let patterns = [FULL, FULL, FULL, FULL, FULL, 0b101];
    assert_stable(&patterns, 5, 0);
    assert_stable(&[FULL; 7], 6, 1);
    assert_stable(&[FULL, FULL, FULL, FULL, 0b010], 4, 1);
}

#[test]
fn edge_block_of_a_two_edge_layer_under_load_is_unstable() {
    // Layer 3 keeps only its two edge blocks; deleting one leaves a lone edge block.
    assert_unstable(&[FULL, FULL, FULL, 0b101, FULL, FULL, FULL], 3, 0);
}

#[test]
fn middle_of_an_edge_and_middle_layer_under_load_is_unstable() {
    // Layer 2 has an edge block and the middle one: deleting the middle leaves a lone edge.
    assert_unstable(&[FULL, FULL, 0b011, FULL, FULL, FULL], 2, 1);
}

#[test]
fn lone_centre_block_under_load_is_unstable() {
    assert_unstable(&[FULL, FULL, 0b010, FULL, FULL], 2, 1);
}

#[test]
fn middle_of_a_reduced_layer_under_a_loaded_layer_is_unstable() {
    // Layer 4 = edge + middle with a full layer on it: the middle carries the upper tower's
    // centre of mass; removing it tips the upper tower onto the lone edge.
    assert_unstable(&[FULL, FULL, FULL, FULL, 0b110, FULL, FULL, FULL], 4, 1);
}

#[test]
fn bottom_edge_block_under_a_two_edge_tower_is_unstable() {
    assert_unstable(&[0b101, FULL, FULL, FULL, FULL], 0, 2);
}
