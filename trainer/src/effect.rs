//! The effect-mask head (thesis §3.3): a fully convolutional network that predicts, for each
//! view on its own, which pixels belong to blocks that move when the target is deleted, from
//! that view's RGB-D-M; its loss, its pixel metrics (precision, recall, IoU), and the two
//! baselines it is scored beside (an empty mask; every block whose centre is above the
//! target's top face).

use candle_core::{DType, Device, Tensor};
use candle_nn::{batch_norm, conv2d, BatchNorm, BatchNormConfig, ModuleT, VarBuilder, VarMap};
use serde::{Deserialize, Serialize};

use crate::error::{Result, TrainerError};
use crate::model::{extend_scaled, init_vars, store_norm_stats, Im2col};
use crate::ops::pool;
use crate::tensor::{Sample, CHANNELS};
use farm_schemas::Block;

/// Largest weight of an effect pixel against a background one in the loss. Why weighted at
/// all: effect pixels are rare (most deletions are stable, and a moving block covers a few
/// percent of a view), and unweighted cross-entropy is lowest for the empty mask. The weight
/// of a batch is its background/effect pixel ratio, capped here so a batch with a handful of
/// effect pixels does not swamp the rest. Chosen, not tuned.
pub const MAX_POSITIVE_WEIGHT: f64 = 20.0;

/// The thresholds a run's masks are cut at, the one best on validation kept (by IoU per data
/// point over the unstable scenarios, `EffectScores::selection`). Why
/// not 0.5: the weighting above moves the network's 0.5 to a true chance of about 1/21, so at
/// 0.5 it over-marks, and the cut is chosen on the validation split, as the model is
/// (docs/log/results-2026-12.md "Effect masks (§3.3)").
pub const THRESHOLDS: [f32; 8] = [0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.98, 0.99];

/// The network: a 2×2 space-to-depth, a three-level encoder (3×3 convolutions with batch
/// normalisation, 2×2 max pooling between levels), a decoder that upsamples and concatenates
/// the encoder's level of the same size (a small U-Net), and a 2×2 depth-to-space back to the
/// view's pixels: one logit per pixel.
pub struct EffectNet {
    convs: Vec<(Im2col, Option<(BatchNorm, String)>)>,
}

/// (in, out, batch-normalised) of each 3×3 convolution, in forward order.
const CONVS: [(usize, usize, bool); 6] = [
    (4 * CHANNELS, 32, true),
    (32, 64, true),
    (64, 64, true),
    (128, 32, true),
    (64, 16, true),
    (16, 4, false),
];

impl EffectNet {
    /// Builds the network for `height × width` views (multiples of 8) with weights from `vb`.
    pub fn new(height: usize, width: usize, vb: VarBuilder) -> Result<Self> {
        if height < 8 || width < 8 || !height.is_multiple_of(8) || !width.is_multiple_of(8) {
            return Err(TrainerError::config(
                "views",
                format!("the effect-mask head needs view sizes that are multiples of 8 px, not {width}×{height}"),
            ));
        }
        let mut convs = Vec::with_capacity(CONVS.len());
        for (i, &(cin, cout, norm)) in CONVS.iter().enumerate() {
            let cfg = candle_nn::Conv2dConfig {
                padding: 1,
                ..Default::default()
            };
            // Under `effect.`, so the names read as the MVCNN's do (`init_vars` spots batch
            // normalisation by `.bn`).
            let vb = vb.pp("effect");
            let conv = conv2d(cin, cout, 3, cfg, vb.pp(format!("conv{i}")))?;
            let bn = if norm {
                Some((
                    batch_norm(cout, BatchNormConfig::default(), vb.pp(format!("bn{i}")))?,
                    format!("effect.bn{i}"),
                ))
            } else {
                None
            };
            convs.push((Im2col::new(&conv, 3, 1)?, bn));
        }
        Ok(EffectNet { convs })
    }

    fn conv(&self, i: usize, x: &Tensor, train: bool) -> candle_core::Result<Tensor> {
        let (c, bn) = &self.convs[i];
        let y = c.forward(x)?;
        match bn {
            Some((bn, _)) => bn.forward_t(&y, train)?.relu(),
            None => Ok(y),
        }
    }

    /// `[N, 5, H, W]` scaled views → `[N, 1, H, W]` logits.
    pub fn forward(&self, views: &Tensor, train: bool) -> Result<Tensor> {
        let (_, _, h, w) = views.dims4()?;
        let x = candle_nn::ops::pixel_unshuffle(views, 2)?;
        let e1 = self.conv(0, &x, train)?;
        let e2 = self.conv(1, &pool(&e1, 2)?, train)?;
        let e3 = self.conv(2, &pool(&e2, 2)?, train)?;
        let u2 = e3.upsample_nearest2d(h / 4, w / 4)?;
        let d2 = self.conv(3, &Tensor::cat(&[&u2, &e2], 1)?, train)?;
        let u1 = d2.upsample_nearest2d(h / 2, w / 2)?;
        let d1 = self.conv(4, &Tensor::cat(&[&u1, &e1], 1)?, train)?;
        let out = self.conv(5, &d1, train)?;
        Ok(candle_nn::ops::pixel_shuffle(&out, 2)?)
    }

    /// Weighted binary cross-entropy of `forward` against `[N, 1, H, W]` masks in {0, 1}
    /// (`train`: batch statistics in batch normalisation).
    pub fn loss(&self, views: &Tensor, masks: &Tensor, train: bool) -> Result<Tensor> {
        let logits = self.forward(views, train)?;
        let positive = masks.sum_all()?.to_scalar::<f32>()? as f64;
        let total = masks.elem_count() as f64;
        let weight = if positive > 0.0 {
            ((total - positive) / positive).clamp(1.0, MAX_POSITIVE_WEIGHT)
        } else {
            1.0
        };
        // max(x, 0) − x·y + log(1 + e^−|x|), the form that never takes the log of 0
        // ([`crate::model::bce_with_logits`]), per pixel, effect pixels weighted.
        let softplus = logits.abs()?.neg()?.exp()?.affine(1.0, 1.0)?.log()?;
        let per_pixel = ((logits.relu()? - (&logits * masks)?)? + softplus)?;
        let weights = masks.affine(weight - 1.0, 1.0)?;
        Ok((per_pixel * weights)?.mean_all()?)
    }

    /// Copies batch normalisation's running statistics into `vars` (see
    /// [`crate::model::Mvcnn::store_stats`]).
    pub fn store_stats(&self, vars: &VarMap) -> Result<()> {
        store_norm_stats(
            vars,
            self.convs
                .iter()
                .filter_map(|(_, bn)| bn.as_ref().map(|(bn, name)| (bn, name.as_str()))),
        )
    }
}

/// A fresh network and its variables, seeded.
pub fn fresh(
    height: usize,
    width: usize,
    device: &Device,
    seed: u64,
) -> Result<(VarMap, EffectNet)> {
    let vars = VarMap::new();
    let vb = VarBuilder::from_varmap(&vars, DType::F32, device);
    let net = EffectNet::new(height, width, vb)?;
    init_vars(&vars, device, seed)?;
    Ok((vars, net))
}

/// Every view of `samples` as one batch: `[N, 5, H, W]` scaled inputs and `[N, 1, H, W]`
/// effect masks.
pub fn view_batch(samples: &[&Sample], device: &Device) -> Result<(Tensor, Tensor)> {
    let Some(first) = samples.first() else {
        return Err(TrainerError::config("batch", "no scenarios to stack"));
    };
    let (h, w) = (first.height, first.width);
    let views: usize = samples.iter().map(|s| s.view_count()).sum();
    let mut inputs = Vec::with_capacity(views * CHANNELS * h * w);
    let mut masks = Vec::with_capacity(views * h * w);
    let mut n = 0;
    for s in samples {
        if (s.height, s.width) != (h, w) {
            return Err(TrainerError::config(
                "views",
                format!(
                    "views of {}×{} and {w}×{h} px in one batch: a dataset must use one size",
                    s.width, s.height
                ),
            ));
        }
        for v in s.views() {
            extend_scaled(&mut inputs, v.rgbdm);
            masks.extend_from_slice(v.effect);
            n += 1;
        }
    }
    Ok((
        Tensor::from_vec(inputs, (n, CHANNELS, h, w), device)?,
        Tensor::from_vec(masks, (n, 1, h, w), device)?,
    ))
}

/// Pixel counts of predicted masks against true ones, summed over a split.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct PixelCounts {
    /// Predicted and true.
    pub tp: u64,
    /// Predicted, not true.
    pub fp: u64,
    /// True, not predicted.
    pub fn_: u64,
    /// Neither.
    pub tn: u64,
}

impl PixelCounts {
    /// Adds one mask pair (`pred` thresholded at 0.5, `truth` in {0, 1}).
    pub fn add(&mut self, pred: &[f32], truth: &[f32]) {
        self.add_at(pred, truth, 0.5);
    }

    /// Adds one mask pair, `pred` marked where it is at least `threshold`.
    pub fn add_at(&mut self, pred: &[f32], truth: &[f32], threshold: f32) {
        debug_assert_eq!(pred.len(), truth.len());
        for (&p, &t) in pred.iter().zip(truth) {
            match (p >= threshold, t >= 0.5) {
                (true, true) => self.tp += 1,
                (true, false) => self.fp += 1,
                (false, true) => self.fn_ += 1,
                (false, false) => self.tn += 1,
            }
        }
    }

    /// TP / (TP + FP); 0 when nothing was predicted.
    pub fn precision(&self) -> f64 {
        ratio(self.tp, self.tp + self.fp)
    }

    /// TP / (TP + FN); 0 when nothing was true.
    pub fn recall(&self) -> f64 {
        ratio(self.tp, self.tp + self.fn_)
    }

    /// TP / (TP + FP + FN): intersection over union of all predicted and true pixels.
    pub fn iou(&self) -> f64 {
        ratio(self.tp, self.tp + self.fp + self.fn_)
    }
}

/// Figures averaged over data points, as the thesis scores Table 5.6: each scenario's mask pair
/// (all its views) scored on its own, then the mean over scenarios. A scenario with neither a
/// true nor a predicted pixel (a stable deletion, correctly left empty) scores 1 for both; one
/// with nothing predicted but something true scores 0 precision, as it scores 0 IoU.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct PointScores {
    /// Scenarios scored.
    pub points: u64,
    /// Mean IoU per scenario.
    pub iou: f64,
    /// Mean precision per scenario.
    pub precision: f64,
}

/// Accumulates [`PointScores`].
#[derive(Debug, Clone, Copy, Default)]
pub struct PointSums {
    points: u64,
    iou: f64,
    precision: f64,
}

impl PointSums {
    /// Adds one scenario's mask pair, `pred` marked where it is at least `threshold`; returns
    /// that data point's IoU (what a scene-resampled interval resamples).
    pub fn add_at(&mut self, pred: &[f32], truth: &[f32], threshold: f32) -> f64 {
        let mut c = PixelCounts::default();
        c.add_at(pred, truth, threshold);
        let nothing = c.tp + c.fp + c.fn_ == 0;
        let iou = if nothing { 1.0 } else { c.iou() };
        self.points += 1;
        self.iou += iou;
        self.precision += if c.tp + c.fp == 0 {
            f64::from(u8::from(c.fn_ == 0))
        } else {
            c.precision()
        };
        iou
    }

    /// The means so far.
    pub fn scores(&self) -> PointScores {
        let n = self.points.max(1) as f64;
        PointScores {
            points: self.points,
            iou: self.iou / n,
            precision: self.precision / n,
        }
    }
}

fn ratio(a: u64, b: u64) -> f64 {
    if b == 0 {
        0.0
    } else {
        a as f64 / b as f64
    }
}

/// Height of a block's highest corner and its centre (m).
fn top_and_centre(b: &Block) -> (f64, f64) {
    let [w, x, y, z] = b.quaternion;
    // Third row of the rotation matrix: how each local axis contributes to world z.
    let row = [
        2.0 * (x * z - w * y),
        2.0 * (y * z + w * x),
        1.0 - 2.0 * (x * x + y * y),
    ];
    let half: f64 = (0..3).map(|i| (row[i] * b.size[i] / 2.0).abs()).sum();
    (b.position[2] + half, b.position[2])
}

/// The blocks (scene indices) whose centre is above the target's top face: the "everything
/// above it moves" baseline.
pub fn blocks_above(blocks: &[Block], target: usize) -> Vec<usize> {
    let Some(t) = blocks.get(target) else {
        return Vec::new();
    };
    let (top, _) = top_and_centre(t);
    blocks
        .iter()
        .enumerate()
        .filter(|&(i, b)| i != target && top_and_centre(b).1 > top)
        .map(|(i, _)| i)
        .collect()
}

/// The "above the target" baseline's masks for every view of `s` (`[V, H, W]`, in {0, 1}),
/// from its segmentation.
pub fn above_masks(s: &Sample) -> Vec<f32> {
    let mut hit = [false; 256];
    for i in blocks_above(&s.blocks, s.label.target as usize) {
        if let Some(h) = hit.get_mut(i + 1) {
            *h = true;
        }
    }
    s.segmentation
        .iter()
        .map(|&id| f32::from(u8::from(hit[id as usize])))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn per_point_scores_average_each_scenario_and_count_a_right_empty_mask_as_one() {
        let mut p = PointSums::default();
        // Right and empty: 1, 1.
        p.add_at(&[0.0, 0.0], &[0.0, 0.0], 0.5);
        // Half right: IoU 1/2 (one of two marked pixels true), precision 1/2.
        p.add_at(&[1.0, 1.0], &[1.0, 0.0], 0.5);
        // Missed everything: 0, 0.
        p.add_at(&[0.0, 0.0], &[1.0, 1.0], 0.5);
        let s = p.scores();
        assert_eq!(s.points, 3);
        assert!((s.iou - 0.5).abs() < 1e-12, "{s:?}");
        assert!((s.precision - 0.5).abs() < 1e-12, "{s:?}");
        // Pooled over pixels the same masks give IoU 1/4: the two ways differ.
        let mut c = PixelCounts::default();
        c.add(
            &[0.0, 0.0, 1.0, 1.0, 0.0, 0.0],
            &[0.0, 0.0, 1.0, 0.0, 1.0, 1.0],
        );
        assert!((c.iou() - 0.25).abs() < 1e-12);
    }

    #[test]
    fn the_head_predicts_one_logit_per_pixel_of_every_view() {
        let dev = Device::Cpu;
        let (_, net) = fresh(64, 64, &dev, 1).unwrap();
        let x = Tensor::zeros((3, CHANNELS, 64, 64), DType::F32, &dev).unwrap();
        assert_eq!(net.forward(&x, false).unwrap().dims(), &[3, 1, 64, 64]);
        let (_, net) = fresh(32, 48, &dev, 1).unwrap();
        let x = Tensor::zeros((2, CHANNELS, 32, 48), DType::F32, &dev).unwrap();
        assert_eq!(net.forward(&x, true).unwrap().dims(), &[2, 1, 32, 48]);
        assert!(fresh(60, 64, &dev, 1).is_err());
    }

    #[test]
    fn a_few_steps_on_one_batch_lower_the_loss() {
        // The mask is the target channel's square shifted up: learnable from the input.
        let dev = Device::Cpu;
        let (vars, net) = fresh(32, 32, &dev, 3).unwrap();
        let (n, h, w) = (4, 32, 32);
        let mut x = vec![0f32; n * CHANNELS * h * w];
        let mut m = vec![0f32; n * h * w];
        for k in 0..n {
            let (r0, c0) = (8 + 2 * k, 4 + 3 * k);
            for r in r0..r0 + 8 {
                for c in c0..c0 + 8 {
                    x[(k * CHANNELS + 4) * h * w + r * w + c] = 1.0;
                    m[k * h * w + (r - 6) * w + c] = 1.0;
                }
            }
        }
        let x = Tensor::from_vec(x, (n, CHANNELS, h, w), &dev).unwrap();
        let m = Tensor::from_vec(m, (n, 1, h, w), &dev).unwrap();
        use candle_nn::Optimizer;
        let mut opt = candle_nn::AdamW::new(
            vars.all_vars(),
            candle_nn::ParamsAdamW {
                lr: 3e-3,
                weight_decay: 0.0,
                ..Default::default()
            },
        )
        .unwrap();
        let first = net.loss(&x, &m, true).unwrap().to_scalar::<f32>().unwrap();
        for _ in 0..30 {
            let l = net.loss(&x, &m, true).unwrap();
            opt.backward_step(&l).unwrap();
        }
        let last = net.loss(&x, &m, true).unwrap().to_scalar::<f32>().unwrap();
        assert!(last < 0.5 * first, "loss {first} → {last}");
    }

    #[test]
    fn pixel_counts_give_precision_recall_and_iou() {
        let mut c = PixelCounts::default();
        c.add(&[1.0, 1.0, 0.0, 0.0, 0.9], &[1.0, 0.0, 1.0, 0.0, 1.0]);
        assert_eq!((c.tp, c.fp, c.fn_, c.tn), (2, 1, 1, 1));
        assert!((c.precision() - 2.0 / 3.0).abs() < 1e-12);
        assert!((c.recall() - 2.0 / 3.0).abs() < 1e-12);
        assert!((c.iou() - 0.5).abs() < 1e-12);
        // The empty mask: nothing predicted, nothing right.
        let mut e = PixelCounts::default();
        e.add(&[0.0; 3], &[1.0, 0.0, 1.0]);
        assert_eq!((e.precision(), e.recall(), e.iou()), (0.0, 0.0, 0.0));
        // A higher cut drops the unsure pixel, right or wrong.
        let mut h = PixelCounts::default();
        h.add_at(&[0.99, 0.7, 0.7, 0.1], &[1.0, 1.0, 0.0, 0.0], 0.9);
        assert_eq!((h.tp, h.fp, h.fn_, h.tn), (1, 0, 1, 2));
    }

    #[test]
    fn blocks_above_the_targets_top_face_are_those_resting_higher() {
        let flat = |z: f64| farm_schemas::Block {
            size: [0.075, 0.025, 0.015],
            position: [0.0, 0.0, z],
            quaternion: [1.0, 0.0, 0.0, 0.0],
            mass: None,
            friction: None,
        };
        // Three flat blocks in a stack and one standing on end beside the bottom one.
        let mut standing = flat(0.0375);
        standing.position[0] = 0.1;
        let s = std::f64::consts::FRAC_1_SQRT_2;
        standing.quaternion = [s, 0.0, s, 0.0];
        let blocks = vec![flat(0.0075), flat(0.0225), flat(0.0375), standing];
        assert_eq!(blocks_above(&blocks, 0), vec![1, 2, 3]);
        assert_eq!(blocks_above(&blocks, 1), vec![2, 3]);
        assert_eq!(blocks_above(&blocks, 2), Vec::<usize>::new());
        // The standing block's top is 0.075 m high: nothing's centre is above it.
        assert_eq!(blocks_above(&blocks, 3), Vec::<usize>::new());
    }
}
