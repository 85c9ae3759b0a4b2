//! Clutter scenes: 2–5 blocks dropped one after another from a few centimetres with random
//! orientation, each left to settle; blocks not at rest on the table area are discarded.

use farm_schemas::{Block, RejectReason, Scene, SceneId, SceneKey, JENGA_BLOCK_SIZE};

use super::SCENE_AREA_HALF_M;
use crate::physics::settle::max_speeds;
use crate::physics::SimWorld;
use farm_plan::config::PhysicsConfig;
use farm_schemas::rng::{Purpose, Stream};

/// Half side of the square the drop points are drawn from (m). Small enough that blocks land on
/// each other and form support relations (the thesis' Clutter is 37 % unstable); the thesis
/// gives no table size, so the spread is a choice (docs/physics.md "Thesis preset beside the
/// thesis (Table 4.1, 4.2)").
pub const DROP_SPREAD_M: f64 = 0.04;
/// Clearance between a dropped block and the pile below it (m): "a small distance above".
const DROP_CLEARANCE_M: (f64, f64) = (0.01, 0.03);
/// Relative dimension jitter is clipped to this many σ so a block never degenerates.
const SIZE_JITTER_CLIP: f64 = 3.0;
/// Simulated time each dropped block gets to come to rest before the next one (s).
const DROP_SETTLE_S: f64 = 1.5;

/// Drops `key.param` blocks; `size_jitter` is the relative σ of the dimension noise option.
pub fn generate(
    seed: u64,
    key: SceneKey,
    size_jitter: f64,
    physics: &PhysicsConfig,
) -> Result<Vec<Block>, RejectReason> {
    let n = key.param.max(1) as usize;
    let mut rng = Stream::for_scene(seed, key, Purpose::Layout);
    let mut noise = Stream::for_scene(seed, key, Purpose::Noise);
    let empty = Scene {
        id: SceneId(0),
        key,
        name: None,
        blocks: Vec::new(),
    };
    let mut sim = SimWorld::build(&empty, physics);
    let mut blocks = Vec::with_capacity(n);
    for _ in 0..n {
        let mut size = JENGA_BLOCK_SIZE;
        if size_jitter > 0.0 {
            for s in &mut size {
                let r = (noise.normal() * size_jitter).clamp(
                    -SIZE_JITTER_CLIP * size_jitter,
                    SIZE_JITTER_CLIP * size_jitter,
                );
                *s *= 1.0 + r.max(-0.5);
            }
        }
        let x = rng.range(-DROP_SPREAD_M, DROP_SPREAD_M);
        let y = rng.range(-DROP_SPREAD_M, DROP_SPREAD_M);
        let q = rng.unit_quaternion();
        let top = (0..sim.len())
            .map(|i| {
                sim.corners(i)
                    .iter()
                    .map(|c| f64::from(c.z))
                    .fold(0.0, f64::max)
            })
            .fold(0.0, f64::max);
        let radius = 0.5 * (size[0] * size[0] + size[1] * size[1] + size[2] * size[2]).sqrt();
        let z = top + radius + rng.range(DROP_CLEARANCE_M.0, DROP_CLEARANCE_M.1);
        let b = Block::new(size, [x, y, z], q);
        sim.add_block(&b, physics);
        blocks.push(b);
        for _ in 0..physics.steps_for(DROP_SETTLE_S) {
            sim.step();
        }
        let Some((lin, _)) = max_speeds(&sim) else {
            return Err(RejectReason::PhysicsBlowUp);
        };
        if lin > physics.blow_up_speed_mps {
            return Err(RejectReason::PhysicsBlowUp);
        }
    }
    let settled = sim.blocks_at_current_pose(&blocks);
    let kept: Vec<Block> = settled
        .into_iter()
        .enumerate()
        .filter(|(i, b)| {
            let at_rest = f64::from(sim.linvel(*i).length()) < physics.settle_speed_mps * 10.0
                && f64::from(sim.angvel(*i).length()) < physics.settle_spin_radps * 10.0;
            let on_table = b.position[0].abs() <= SCENE_AREA_HALF_M
                && b.position[1].abs() <= SCENE_AREA_HALF_M
                && b.position[2] > 0.0;
            at_rest && on_table
        })
        .map(|(_, b)| b)
        .collect();
    if kept.is_empty() {
        return Err(RejectReason::NoBlocks);
    }
    Ok(kept)
}
