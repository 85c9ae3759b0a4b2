//! Samples as a model eats them: per view one RGB-D-M tensor (channels R, G, B in [0, 1], depth
//! in metres, the target's mask in {0, 1}; thesis Fig. 3.1) laid out channel-major `[5, H, W]`,
//! and the effect mask (blocks that move when the target is removed), with every label.

use farm_dataset::ShardSample;
use farm_schemas::ScenarioLabel;

/// Channels of the RGB-D-M tensor.
pub const CHANNELS: usize = 5;

/// One view.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewTensor {
    /// Width (px).
    pub width: usize,
    /// Height (px).
    pub height: usize,
    /// `[5, H, W]`, channel-major: R, G, B, depth (m), target mask.
    pub rgbdm: Vec<f32>,
    /// `[H, W]`: 1 where a block the deletion moves is visible, else 0.
    pub effect: Vec<f32>,
}

/// One training sample.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// Every label (agnostic, and the skill-specific ones when the job computed them).
    pub label: ScenarioLabel,
    /// Per view, in camera order.
    pub views: Vec<ViewTensor>,
    /// Position in the epoch's global order (the same for every world size).
    pub global_position: u64,
    /// The shard it came from (manifest-relative path) and its position there.
    pub shard: String,
    /// Position in that shard.
    pub index: u64,
}

impl Sample {
    /// Bytes of decoded tensors (what read throughput is measured in).
    pub fn tensor_bytes(&self) -> usize {
        self.views
            .iter()
            .map(|v| 4 * (v.rgbdm.len() + v.effect.len()))
            .sum()
    }
}

/// Builds the tensors of a decoded scenario.
pub fn from_shard_sample(s: &ShardSample, global_position: u64, shard: &str, index: u64) -> Sample {
    // Segmentation ids are block index + 1 (0 = background).
    let target_id = s.label.target.saturating_add(1);
    let mut moves = [false; 256];
    for &b in &s.label.agnostic.effect {
        if let Some(m) = moves.get_mut(b as usize + 1) {
            *m = true;
        }
    }
    let views = s
        .views
        .iter()
        .map(|v| {
            let (w, h) = (v.width as usize, v.height as usize);
            let n = w * h;
            let mut t = vec![0f32; CHANNELS * n];
            let (rgb_part, rest) = t.split_at_mut(3 * n);
            let (r, gb) = rgb_part.split_at_mut(n);
            let (g, b) = gb.split_at_mut(n);
            let (d, m) = rest.split_at_mut(n);
            // A table gives exactly v / 255 (a multiply by 1/255 differs in the last bit).
            let unit: [f32; 256] = std::array::from_fn(|v| v as f32 / 255.0);
            for (i, px) in v.rgb.chunks_exact(3).enumerate() {
                r[i] = unit[px[0] as usize];
                g[i] = unit[px[1] as usize];
                b[i] = unit[px[2] as usize];
            }
            d.copy_from_slice(&v.depth);
            let mut effect = vec![0f32; n];
            for (i, &id) in v.segmentation.iter().enumerate() {
                m[i] = f32::from(u8::from(u32::from(id) == target_id));
                effect[i] = f32::from(u8::from(moves[id as usize]));
            }
            ViewTensor {
                width: w,
                height: h,
                rgbdm: t,
                effect,
            }
        })
        .collect();
    Sample {
        label: s.label.clone(),
        views,
        global_position,
        shard: shard.to_string(),
        index,
    }
}
