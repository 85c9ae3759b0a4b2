//! The thesis' multi-view CNN (§3.1.2, §4.2, Fig. 3.2): a CNN shared by every RGB-D-M view,
//! element-wise max view pooling, one 256-unit hidden layer, and a head per task. Two sizes:
//! `small` for CPUs and `alexnet` (AlexNet's five convolutions, for 224 px views on GPUs).

use candle_core::{DType, Device, Module, Tensor};
use candle_nn::{
    batch_norm, conv2d, linear, BatchNorm, BatchNormConfig, Conv2d, Conv2dConfig, Linear, ModuleT,
    VarBuilder, VarMap,
};
use serde::{Deserialize, Serialize};

use crate::error::{Result, TrainerError};
use crate::kernels::block::FastBlock;
use crate::kernels::s2d::SpaceToDepth as FastSpaceToDepth;
use crate::tensor::CHANNELS;
use farm_schemas::rng::Stream;

use crate::ops::max_pool;
pub use crate::ops::{bce_with_logits, huber};
pub use crate::task::{TargetKind, Task, Variant};

/// Everything needed to rebuild a network (saved beside its weights).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelConfig {
    /// Network size.
    pub variant: Variant,
    /// Head.
    pub task: Task,
    /// View height (px).
    pub height: usize,
    /// View width (px).
    pub width: usize,
    /// Hidden units of the classification part (256 in the thesis).
    pub hidden: usize,
}

/// Which kernels run the small model's convolution blocks (the same variables, the same
/// checkpoints, the same function within float rounding; test
/// `trainer/tests/kernels.rs`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kernels {
    /// candle's own ops (an im2col convolution, `BatchNorm`, ReLU, pooling), on any device:
    /// the reference, and the GPU path.
    Candle,
    /// The farm's CPU kernels ([`crate::kernels`]): each block's convolution as chunked
    /// matrix products, and normalisation, ReLU and pooling in one pass. The CPU default for
    /// the small model.
    Fast,
}

impl Kernels {
    /// What a network on `device` runs by default.
    pub fn default_for(variant: Variant, device: &Device) -> Self {
        if variant == Variant::Small && device.is_cpu() {
            Kernels::Fast
        } else {
            Kernels::Candle
        }
    }
}

/// (in, out, kernel, padding, stride, max pooling after: kernel, stride).
type ConvSpec = (usize, usize, usize, usize, usize, Option<(usize, usize)>);

enum Layer {
    Conv(Conv2d),
    /// A stride-1 convolution as im2col + one matrix product (see [`Im2col`]).
    Im2col(Im2col),
    Relu,
    /// `[N, C, H, W]` → `[N, 4C, H/2, W/2]`, each 2×2 block's pixels as channels.
    SpaceToDepth,
    /// Max pooling: kernel, stride.
    Pool(usize, usize),
    /// Batch normalisation and the variable prefix its running statistics are saved under.
    Norm(BatchNorm, String),
    /// [`Layer::SpaceToDepth`] on the CPU kernels, into the channel-major layout
    /// (`[4C, N, H/2, W/2]`) the fast blocks work in.
    FastSpaceToDepth,
    /// A whole block on the CPU kernels, channel-major in and out.
    Fast(FastBlock),
    /// Channel-major back to `[N, C, H, W]`, after the last fast block.
    ToNchw,
}

/// The MVCNN.
pub struct Mvcnn {
    cfg: ModelConfig,
    layers: Vec<Layer>,
    fc: Linear,
    head: Linear,
    /// Training forward passes so far: keys the dropout masks, so a seeded run repeats
    /// (candle's own CPU generator cannot be seeded).
    passes: std::cell::Cell<u64>,
    /// Seed of the dropout masks.
    seed: std::cell::Cell<u64>,
}

/// Dropout probability of the hidden layer while training.
const DROPOUT: f32 = 0.5;

/// Per-channel affine input scaling, so every channel starts near [-1, 1]: RGB is in [0, 1];
/// depth is metres from a camera 0.32 m from the scene centre (render defaults), so the table
/// and blocks sit in ≈0.2–0.6 m; the mask is {0, 1} and is kept as is.
const INPUT_SCALE: [(f32, f32); CHANNELS] = [
    (2.0, -1.0),
    (2.0, -1.0),
    (2.0, -1.0),
    (5.0, -2.0),
    (1.0, 0.0),
];

/// Appends one `[5, H, W]` view to `out` with `INPUT_SCALE` applied, in one pass over it (the
/// reader's copy is the cost that stacking adds to a step: docs/benchmarks.md "Training the
/// MVCNN").
pub fn extend_scaled(out: &mut Vec<f32>, rgbdm: &[f32]) {
    let n = rgbdm.len() / CHANNELS;
    for (c, chunk) in rgbdm.chunks_exact(n.max(1)).enumerate() {
        let (a, b) = INPUT_SCALE[c % CHANNELS];
        out.extend(chunk.iter().map(|v| v * a + b));
    }
}

impl Mvcnn {
    /// Builds the network with weights from `vb` (fresh ones from a [`VarMap`]), on the
    /// kernels its device runs by default ([`Kernels::default_for`]).
    pub fn new(cfg: ModelConfig, vb: VarBuilder) -> Result<Self> {
        let kernels = Kernels::default_for(cfg.variant, vb.device());
        Self::with_kernels(cfg, vb, kernels)
    }

    /// Builds the network on the given kernels; the fast ones exist for the small model on
    /// the CPU only.
    pub fn with_kernels(cfg: ModelConfig, vb: VarBuilder, kernels: Kernels) -> Result<Self> {
        if kernels == Kernels::Fast && (cfg.variant != Variant::Small || !vb.device().is_cpu()) {
            return Err(TrainerError::config(
                "kernels",
                "the fast kernels run the small model on the CPU only",
            ));
        }
        if cfg.height < 32 || cfg.width < 32 {
            return Err(TrainerError::config(
                "views",
                format!(
                    "views of {}×{} px are too small (32 px at least)",
                    cfg.width, cfg.height
                ),
            ));
        }
        let pad = |padding: usize, stride: usize| Conv2dConfig {
            padding,
            stride,
            ..Default::default()
        };
        let fvb = vb.pp("features");
        let mut layers = Vec::new();
        if cfg.variant == Variant::Small {
            if !cfg.height.is_multiple_of(2) || !cfg.width.is_multiple_of(2) {
                return Err(TrainerError::config(
                    "views",
                    format!(
                        "the small model needs even view sizes, not {}×{} px",
                        cfg.width, cfg.height
                    ),
                ));
            }
            layers.push(if kernels == Kernels::Fast {
                Layer::FastSpaceToDepth
            } else {
                Layer::SpaceToDepth
            });
        }
        let specs: &[ConvSpec] = match cfg.variant {
            // (in, out, kernel, padding, stride, pool after)
            Variant::Small => &[
                (4 * CHANNELS, 16, 3, 1, 1, Some((2, 2))),
                (16, 32, 3, 1, 1, Some((2, 2))),
                (32, 64, 3, 1, 1, Some((2, 2))),
                (64, 64, 3, 1, 1, Some((2, 2))),
            ],
            Variant::Alexnet => &[
                (CHANNELS, 64, 11, 2, 4, Some((3, 2))),
                (64, 192, 5, 2, 1, Some((3, 2))),
                (192, 384, 3, 1, 1, None),
                (384, 256, 3, 1, 1, None),
                (256, 256, 3, 1, 1, Some((3, 2))),
            ],
        };
        for (i, &(cin, cout, k, p, s, pool)) in specs.iter().enumerate() {
            if kernels == Kernels::Fast {
                debug_assert!(s == 1 && pool == Some((2, 2)) && p == k / 2);
                layers.push(Layer::Fast(FastBlock::new(
                    cin,
                    cout,
                    k,
                    fvb.pp(i),
                    fvb.pp(format!("bn{i}")),
                )?));
                continue;
            }
            let conv = conv2d(cin, cout, k, pad(p, s), fvb.pp(i))?;
            let small = cfg.variant == Variant::Small;
            layers.push(if s == 1 && small {
                Layer::Im2col(Im2col::new(&conv, k, p)?)
            } else {
                Layer::Conv(conv)
            });
            if small {
                let name = format!("features.bn{i}");
                let bn = batch_norm(cout, BatchNormConfig::default(), fvb.pp(format!("bn{i}")))?;
                layers.push(Layer::Norm(bn, name));
            }
            layers.push(Layer::Relu);
            if let Some((pk, ps)) = pool {
                layers.push(Layer::Pool(pk, ps));
            }
        }
        if kernels == Kernels::Fast {
            layers.push(Layer::ToNchw);
        }
        // The flattened size follows from the view size: measure it once on a zero view.
        let probe = Tensor::zeros(
            (1, CHANNELS, cfg.height, cfg.width),
            DType::F32,
            vb.device(),
        )?;
        let flat = run_layers(&layers, &probe, false)
            .map_err(|e| {
                TrainerError::config(
                    "views",
                    format!(
                        "{}×{} px views do not fit the {:?} network: {e}",
                        cfg.width, cfg.height, cfg.variant
                    ),
                )
            })?
            .dim(1)?;
        let fc = linear(flat, cfg.hidden, vb.pp("fc"))?;
        let head = linear(cfg.hidden, cfg.task.outputs(), vb.pp("head"))?;
        Ok(Mvcnn {
            cfg,
            layers,
            fc,
            head,
            passes: std::cell::Cell::new(0),
            seed: std::cell::Cell::new(0),
        })
    }

    /// Seeds the dropout masks of the training passes that follow.
    pub fn seed_dropout(&self, seed: u64) {
        self.seed.set(seed);
        self.passes.set(0);
    }

    /// Inverted dropout with a mask drawn from (seed, pass).
    fn dropout(&self, x: &Tensor) -> Result<Tensor> {
        let pass = self.passes.get();
        self.passes.set(pass + 1);
        let mut rng = Stream::from_words(&[self.seed.get(), 0x64726f70, pass]);
        let keep = 1.0 - DROPOUT;
        let mask: Vec<f32> = (0..x.elem_count())
            .map(|_| {
                let u = ((rng.next_u64() >> 40) as f32) / (1u64 << 24) as f32;
                if u < keep {
                    1.0 / keep
                } else {
                    0.0
                }
            })
            .collect();
        Ok((x * Tensor::from_vec(mask, x.shape(), x.device())?)?)
    }

    /// The configuration it was built from.
    pub fn config(&self) -> &ModelConfig {
        &self.cfg
    }

    /// `[B, V, 5, H, W]` → `[B, outputs]` raw outputs (before the sigmoid);
    /// `train` uses batch statistics in batch normalisation and updates the running ones.
    pub fn forward(&self, views: &Tensor, train: bool) -> Result<Tensor> {
        let (b, v, c, h, w) = views.dims5()?;
        debug_assert_eq!(c, CHANNELS);
        let feats = run_layers(&self.layers, &views.reshape((b * v, c, h, w))?, train)?;
        let f = feats.dim(1)?;
        // View pooling: element-wise max over the views of each scenario (thesis §3.1.2).
        let pooled = feats.reshape((b, v, f))?.max(1)?;
        let mut hidden = self.fc.forward(&pooled)?.relu()?;
        if train {
            // Dropout on the hidden layer, as in AlexNet's classifier: without it the small
            // model overfits a small training set within a few epochs (docs/log/results-2026-12.md
            // "The run").
            hidden = self.dropout(&hidden)?;
        }
        Ok(self.head.forward(&hidden)?)
    }

    /// Predictions in [0, 1]: the sigmoid of the outputs (probabilities, or continuous labels).
    pub fn predict(&self, views: &Tensor) -> Result<Tensor> {
        let raw = self.forward(views, false)?;
        Ok(candle_nn::ops::sigmoid(&raw)?)
    }

    /// The task's loss against targets `[B, outputs]` (`train`: as in [`Mvcnn::forward`]).
    pub fn loss(&self, views: &Tensor, targets: &Tensor, train: bool) -> Result<Tensor> {
        let raw = self.forward(views, train)?;
        match self.cfg.task {
            Task::Agnostic | Task::Directions => bce_with_logits(&raw, targets),
            // The thesis clamps the output to [0, 1]; a clamp has no gradient outside it, and
            // a freshly initialised head starts there for most scenarios (measured: whole
            // layers received no update in the first step), so the output is squashed by a
            // sigmoid instead — the same range, with a gradient everywhere.
            Task::DirectionsContinuous => huber(&candle_nn::ops::sigmoid(&raw)?, targets),
        }
    }
}

/// A stride-1 convolution computed as im2col (k² shifted slices of the padded input, stacked)
/// and one batched matrix product, sharing the weights of a [`Conv2d`] (same names and shapes,
/// so checkpoints are interchangeable). Why: candle's CPU backward of `conv2d` goes through a
/// direct `conv_transpose2d`, which made a training step many times a forward pass; slices,
/// stacks and matrix products have cheap gradients (docs/benchmarks.md "Training the MVCNN").
pub(crate) struct Im2col {
    weight: Tensor,
    bias: Option<Tensor>,
    k: usize,
    padding: usize,
}

impl Im2col {
    pub(crate) fn new(conv: &Conv2d, k: usize, padding: usize) -> candle_core::Result<Self> {
        let (cout, cin, kh, kw) = conv.weight().dims4()?;
        debug_assert_eq!((kh, kw), (k, k));
        Ok(Im2col {
            weight: conv.weight().reshape((cout, cin * k * k))?,
            bias: conv.bias().cloned(),
            k,
            padding,
        })
    }

    pub(crate) fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let (n, c, h, w) = x.dims4()?;
        // Keep every buffer under glibc's largest mmap threshold (32 MiB, which the `farm`
        // binary sets for training): bigger ones are mmapped and page-faulted afresh on every
        // step.
        let per_image = 4 * c * self.k * self.k * h * w;
        let chunk = ((24 << 20) / per_image.max(1)).max(1);
        if n > chunk {
            let parts = (0..n)
                .step_by(chunk)
                .map(|i| self.forward_chunk(&x.narrow(0, i, chunk.min(n - i))?))
                .collect::<candle_core::Result<Vec<_>>>()?;
            return Tensor::cat(&parts, 0);
        }
        self.forward_chunk(x)
    }

    fn forward_chunk(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let (n, c, h, w) = x.dims4()?;
        let (k, p) = (self.k, self.padding);
        let (ho, wo) = (h + 2 * p + 1 - k, w + 2 * p + 1 - k);
        let xp = x.pad_with_zeros(2, p, p)?.pad_with_zeros(3, p, p)?;
        let mut shifted = Vec::with_capacity(k * k);
        for dy in 0..k {
            for dx in 0..k {
                shifted.push(xp.narrow(2, dy, ho)?.narrow(3, dx, wo)?);
            }
        }
        // [N, C, k², Ho, Wo]: channel-major then kernel offset, the order of the weight's rows.
        let cols = Tensor::stack(&shifted, 2)?.reshape((n, c * k * k, ho * wo))?;
        let cout = self.weight.dim(0)?;
        let mut y = self.weight.broadcast_left(n)?.matmul(&cols)?;
        if let Some(b) = &self.bias {
            y = y.broadcast_add(&b.reshape((1, cout, 1))?)?;
        }
        y.reshape((n, cout, ho, wo))
    }
}

impl Mvcnn {
    /// Copies the running statistics of batch normalisation into `vars`, so a checkpoint
    /// holds them (candle keeps them in variables of the layer's own, outside the map).
    pub fn store_stats(&self, vars: &VarMap) -> Result<()> {
        store_norm_stats(
            vars,
            self.layers.iter().filter_map(|l| match l {
                Layer::Norm(bn, name) => Some((bn, name.as_str())),
                _ => None,
            }),
        )
    }
}

fn run_layers(layers: &[Layer], x: &Tensor, train: bool) -> candle_core::Result<Tensor> {
    let mut x = x.clone();
    for layer in layers {
        x = match layer {
            Layer::Norm(bn, _) => bn.forward_t(&x, train)?,
            Layer::Conv(c) => c.forward(&x)?,
            Layer::Im2col(c) => c.forward(&x)?,
            Layer::Relu => x.relu()?,
            // candle's pixel unshuffle is the reshape–permute–reshape this layer was written as
            // by hand (channel `4c + 2·(y mod 2) + x mod 2`): the same ops, so the same output
            // and gradient bits (test `candles_pixel_unshuffle_is_the_hand_written_space_to_depth
            // _and_its_gradient`) and the same time within noise (`--example candle_ops`;
            // docs/benchmarks.md "Training the MVCNN").
            Layer::SpaceToDepth => candle_nn::ops::pixel_unshuffle(&x, 2)?,
            Layer::Pool(k, s) => max_pool(&x, *k, *s)?,
            Layer::FastSpaceToDepth => x.contiguous()?.apply_op1(FastSpaceToDepth)?,
            Layer::Fast(b) => b.forward(&x, train)?,
            Layer::ToNchw => x.transpose(0, 1)?,
        };
    }
    x.flatten_from(1)
}

/// A fresh network and the variables that hold its weights, initialised from `seed` so a run
/// repeats (candle cannot seed its CPU generator): He-normal weights, σ = √(2 / fan-in), the
/// initialisation for ReLU networks, and zero biases.
pub fn fresh(cfg: ModelConfig, device: &Device, seed: u64) -> Result<(VarMap, Mvcnn)> {
    let kernels = Kernels::default_for(cfg.variant, device);
    fresh_with(cfg, device, seed, kernels)
}

/// [`fresh`] on the given kernels.
pub fn fresh_with(
    cfg: ModelConfig,
    device: &Device,
    seed: u64,
    kernels: Kernels,
) -> Result<(VarMap, Mvcnn)> {
    let vars = VarMap::new();
    let vb = VarBuilder::from_varmap(&vars, DType::F32, device);
    let model = Mvcnn::with_kernels(cfg, vb, kernels)?;
    init_vars(&vars, device, seed)?;
    Ok((vars, model))
}

/// Seeds every variable of `vars`: He-normal weights from the farm's own stream (candle's CPU
/// generator cannot be seeded), zero biases, identity batch normalisation.
pub(crate) fn init_vars(vars: &VarMap, device: &Device, seed: u64) -> Result<()> {
    let data = vars
        .data()
        .lock()
        .map_err(|_| TrainerError::config("model", "weights lock poisoned"))?;
    let mut names: Vec<&String> = data.keys().collect();
    names.sort();
    for (i, name) in names.into_iter().enumerate() {
        let var = &data[name];
        let dims = var.dims().to_vec();
        let n: usize = dims.iter().product();
        let values = if dims.len() >= 2 {
            let fan_in: usize = dims[1..].iter().product();
            let sigma = (2.0 / fan_in as f64).sqrt();
            let mut rng = Stream::from_words(&[seed, i as u64]);
            (0..n).map(|_| (sigma * rng.normal()) as f32).collect()
        } else if name.ends_with("running_var")
            || (name.contains(".bn") && name.ends_with(".weight"))
        {
            // Batch normalisation starts as the identity: unit scale and variance.
            vec![1f32; n]
        } else {
            vec![0f32; n]
        };
        var.set(&Tensor::from_vec(values, dims, device)?)?;
    }
    Ok(())
}

/// Copies each named batch normalisation's running mean and variance into `vars` (the MVCNN's
/// and the effect-mask head's checkpoints both need them).
pub(crate) fn store_norm_stats<'a>(
    vars: &VarMap,
    norms: impl IntoIterator<Item = (&'a candle_nn::BatchNorm, &'a str)>,
) -> Result<()> {
    let data = vars
        .data()
        .lock()
        .map_err(|_| TrainerError::config("model", "weights lock poisoned"))?;
    for (bn, name) in norms {
        for (suffix, t) in [
            ("running_mean", bn.running_mean()),
            ("running_var", bn.running_var()),
        ] {
            if let Some(v) = data.get(&format!("{name}.{suffix}")) {
                // A copy: the two may share storage, and candle refuses a self-set.
                v.set(&t.copy()?)?;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests;
