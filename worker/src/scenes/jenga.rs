//! Jenga scenes: 5–8 layers of up to three blocks, alternating 90°, at the table centre.
//!
//! Every layer below another has ≥ 2 blocks or only the centred one, and the top layer is not a
//! single edge block — so a lone edge block never appears, and each layer is drawn uniformly
//! from the five remaining patterns. The tower's yaw is a multiple of 90° so the five extraction
//! directions line up with block axes.

use farm_schemas::{Block, SceneKey, JENGA_BLOCK_SIZE};

use super::yaw_quaternion;
use farm_schemas::rng::{Purpose, Stream};

/// Gap between neighbouring blocks of a layer (m): real towers are not perfectly packed, and a
/// zero gap makes neighbours touch sideways and share friction they would not have.
pub const GAP_M: f64 = 0.0005;

/// Layer patterns as bit masks over the three slots (bit 1 = centre): single edge blocks
/// (0b001, 0b100) are excluded by the support rules.
pub const PATTERNS: [u8; 5] = [0b010, 0b011, 0b110, 0b101, 0b111];

/// Generates a tower of `key.param` layers; `jitter_m` is the σ of the position noise option.
pub fn generate(seed: u64, key: SceneKey, jitter_m: f64) -> Vec<Block> {
    let layers = key.param.max(1) as usize;
    let mut rng = Stream::for_scene(seed, key, Purpose::Layout);
    let quarter_turns = rng.below(4);
    let patterns: Vec<u8> = (0..layers)
        .map(|_| PATTERNS[rng.below(PATTERNS.len() as u64) as usize])
        .collect();
    let mut noise = Stream::for_scene(seed, key, Purpose::Noise);
    build(&patterns, quarter_turns, jitter_m, &mut noise)
}

/// Builds a tower from explicit layer patterns (bottom first); used by the generator and by
/// hand-built test cases.
pub fn build(patterns: &[u8], quarter_turns: u64, jitter_m: f64, noise: &mut Stream) -> Vec<Block> {
    let [_, w, h] = JENGA_BLOCK_SIZE;
    let pitch = w + GAP_M;
    let base_yaw = quarter_turns as f64 * std::f64::consts::FRAC_PI_2;
    let mut blocks = Vec::new();
    for (layer, &mask) in patterns.iter().enumerate() {
        // Even layers run along the tower's x axis, odd ones along its y axis.
        let yaw = base_yaw
            + if layer % 2 == 0 {
                0.0
            } else {
                std::f64::consts::FRAC_PI_2
            };
        let (c, s) = (yaw.cos(), yaw.sin());
        for slot in 0..3u8 {
            if mask & (1 << slot) == 0 {
                continue;
            }
            // Slot offset across the block (local y), jitter along it (local x) freely and across
            // it by less than half the gap so neighbours never interpenetrate.
            let mut along = 0.0;
            let mut across = (f64::from(slot) - 1.0) * pitch;
            if jitter_m > 0.0 {
                along += (noise.normal() * jitter_m).clamp(-3.0 * jitter_m, 3.0 * jitter_m);
                across += noise.range(-0.4, 0.4) * GAP_M;
            }
            let x = c * along - s * across;
            let y = s * along + c * across;
            let z = h * (layer as f64 + 0.5);
            blocks.push(Block::new(JENGA_BLOCK_SIZE, [x, y, z], yaw_quaternion(yaw)));
        }
    }
    blocks
}
