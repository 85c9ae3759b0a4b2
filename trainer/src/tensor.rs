//! Samples as a model eats them: per view one RGB-D-M tensor (channels R, G, B in [0, 1], depth
//! in metres, the target's mask in {0, 1}; thesis Fig. 3.1) laid out channel-major `[5, H, W]`,
//! and the effect mask (blocks that move when the target is removed), with every label. A
//! sample's views live in one buffer `[V, 5, H, W]` (and one `[V, H, W]` for the effect masks),
//! so a reader that hands a whole sample on (numpy, a batch) moves it instead of gathering it.

use farm_dataset::ShardSample;
use farm_schemas::{Block, ScenarioLabel};

use crate::error::{Result, TrainerError};

/// Channels of the RGB-D-M tensor.
pub const CHANNELS: usize = 5;

/// One view of a sample, borrowed from its buffers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewTensor<'a> {
    /// Width (px).
    pub width: usize,
    /// Height (px).
    pub height: usize,
    /// `[5, H, W]`, channel-major: R, G, B, depth (m), target mask.
    pub rgbdm: &'a [f32],
    /// `[H, W]`: 1 where a block the deletion moves is visible, else 0.
    pub effect: &'a [f32],
}

/// One training sample.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// Every label (agnostic, and the skill-specific ones when the job computed them).
    pub label: ScenarioLabel,
    /// Width of every view (px).
    pub width: usize,
    /// Height of every view (px).
    pub height: usize,
    /// `[V, 5, H, W]`: every view's RGB-D-M tensor, in camera order.
    pub rgbdm: Vec<f32>,
    /// `[V, H, W]`: every view's effect mask, in camera order.
    pub effect: Vec<f32>,
    /// `[V, H, W]`: every view's instance segmentation (0 = background, k + 1 = block k).
    pub segmentation: Vec<u8>,
    /// The scene's settled blocks (what the geometry-based baseline reads).
    pub blocks: Vec<Block>,
    /// Position in the epoch's global order (the same for every world size).
    pub global_position: u64,
    /// The shard it came from (manifest-relative path) and its position there.
    pub shard: String,
    /// Position in that shard.
    pub index: u64,
}

impl Sample {
    /// Number of views.
    pub fn view_count(&self) -> usize {
        self.effect
            .len()
            .checked_div(self.width * self.height)
            .unwrap_or(0)
    }

    /// The views, in camera order.
    pub fn views(&self) -> impl ExactSizeIterator<Item = ViewTensor<'_>> + Clone {
        let n = self.width * self.height;
        debug_assert_eq!(self.rgbdm.len(), CHANNELS * self.effect.len());
        (0..self.view_count()).map(move |k| ViewTensor {
            width: self.width,
            height: self.height,
            rgbdm: &self.rgbdm[k * CHANNELS * n..(k + 1) * CHANNELS * n],
            effect: &self.effect[k * n..(k + 1) * n],
        })
    }

    /// Bytes of decoded tensors (what read throughput is measured in).
    pub fn tensor_bytes(&self) -> usize {
        4 * (self.rgbdm.len() + self.effect.len())
    }
}

/// Builds the tensors of a decoded scenario; every view must have the first one's size.
pub fn from_shard_sample(
    s: &ShardSample,
    global_position: u64,
    shard: &str,
    index: u64,
) -> Result<Sample> {
    // Segmentation ids are block index + 1 (0 = background).
    let target_id = s.label.target.saturating_add(1);
    let mut moves = [false; 256];
    for &b in &s.label.agnostic.effect {
        if let Some(m) = moves.get_mut(b as usize + 1) {
            *m = true;
        }
    }
    let (w, h) = s
        .views
        .first()
        .map_or((0, 0), |v| (v.width as usize, v.height as usize));
    let n = w * h;
    // Written once each, in order (no zeroed buffer filled afterwards: the reader's copies are
    // what stacking adds to a step; docs/benchmarks.md "Training the MVCNN").
    let mut rgbdm = Vec::with_capacity(s.views.len() * CHANNELS * n);
    let mut effect = Vec::with_capacity(s.views.len() * n);
    let mut segmentation = Vec::with_capacity(s.views.len() * n);
    // A table gives exactly v / 255 (a multiply by 1/255 differs in the last bit).
    let unit: [f32; 256] = std::array::from_fn(|v| v as f32 / 255.0);
    for v in &s.views {
        if (v.width as usize, v.height as usize) != (w, h)
            || v.rgb.len() != 3 * n
            || v.depth.len() != n
            || v.segmentation.len() != n
        {
            return Err(TrainerError::config(
                "views",
                format!(
                    "{shard}: scenario {index}: a {}×{} px view beside {w}×{h} px ones (every view of a scenario must have one size)",
                    v.width, v.height
                ),
            ));
        }
        for c in 0..3 {
            rgbdm.extend(v.rgb.chunks_exact(3).map(|px| unit[px[c] as usize]));
        }
        rgbdm.extend_from_slice(&v.depth);
        rgbdm.extend(
            v.segmentation
                .iter()
                .map(|&id| f32::from(u8::from(u32::from(id) == target_id))),
        );
        effect.extend(
            v.segmentation
                .iter()
                .map(|&id| f32::from(u8::from(moves[id as usize]))),
        );
        segmentation.extend_from_slice(&v.segmentation);
    }
    Ok(Sample {
        label: s.label.clone(),
        width: w,
        height: h,
        rgbdm,
        effect,
        segmentation,
        blocks: s.blocks.clone(),
        global_position,
        shard: shard.to_string(),
        index,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use farm_dataset::ViewImages;
    use farm_schemas::{AgnosticLabel, ExtractionModel, SceneId, SceneKey, SceneKind};

    fn view(w: u32, h: u32, seg: u8) -> ViewImages {
        let n = (w * h) as usize;
        ViewImages {
            width: w,
            height: h,
            rgb: (0..3 * n).map(|i| (i % 256) as u8).collect(),
            depth: (0..n).map(|i| i as f32 * 0.01).collect(),
            segmentation: vec![seg; n],
        }
    }

    fn sample(views: Vec<ViewImages>) -> ShardSample {
        ShardSample {
            label: ScenarioLabel {
                scene: SceneId(3),
                key: SceneKey {
                    kind: SceneKind::Jenga,
                    param: 2,
                    ordinal: 0,
                },
                name: None,
                target: 0,
                num_blocks: 2,
                agnostic: AgnosticLabel {
                    stable: false,
                    max_corner_displacement_m: 0.1,
                    peak_dv_mps: 0.0,
                    effect: vec![1],
                    borderline: false,
                    p_safe: None,
                },
                skill: None,
                extraction: ExtractionModel::default(),
                cross_check: None,
            },
            blocks: vec![],
            message: Default::default(),
            views,
        }
    }

    #[test]
    fn views_share_one_buffer_in_camera_order() {
        // View 0 sees only the target (id 1), view 1 only block 1 (id 2), which the deletion moves.
        let s =
            from_shard_sample(&sample(vec![view(4, 3, 1), view(4, 3, 2)]), 9, "a.mcap", 5).unwrap();
        assert_eq!((s.width, s.height, s.view_count()), (4, 3, 2));
        assert_eq!(s.rgbdm.len(), 2 * CHANNELS * 12);
        let v: Vec<_> = s.views().collect();
        assert_eq!(v[0].rgbdm[4 * 12..], [1.0; 12]);
        assert_eq!(v[1].rgbdm[4 * 12..], [0.0; 12]);
        assert_eq!((v[0].effect, v[1].effect), (&[0.0; 12][..], &[1.0; 12][..]));
        assert_eq!(v[1].rgbdm[0], 0.0);
        assert_eq!(v[1].rgbdm[1], 3.0 / 255.0);
        assert_eq!(v[1].rgbdm[3 * 12 + 2].to_bits(), 0.02f32.to_bits());
        assert_eq!(s.tensor_bytes(), 4 * (2 * 5 * 12 + 2 * 12));
    }

    #[test]
    fn views_of_different_sizes_are_refused_naming_the_shard() {
        let e = from_shard_sample(&sample(vec![view(4, 3, 1), view(3, 4, 1)]), 0, "b.mcap", 7)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("b.mcap: scenario 7: a 3×4 px view beside 4×3 px ones"),
            "{e}"
        );
    }
}
