//! `farm bench train`: how fast the MVCNN runs on synthetic batches — forward only (evaluation)
//! and a full training step (forward, backward, Adam) — in scenarios per second.

use std::time::Instant;

use candle_core::{DType, Device, Tensor};
use candle_nn::{AdamW, Optimizer, ParamsAdamW};
use serde::Serialize;

use crate::error::Result;
use farm_trainer::model::{fresh_with, Kernels, ModelConfig, Task, Variant};
use farm_trainer::tensor::CHANNELS;

/// What one model benchmark measured.
#[derive(Debug, Clone, Serialize)]
pub struct ModelBench {
    /// Network size.
    pub variant: Variant,
    /// Which kernels ran it.
    pub kernels: String,
    /// Where: `cpu` or `cuda`.
    pub device: String,
    /// Scenarios per batch.
    pub batch: usize,
    /// Views per scenario.
    pub views: usize,
    /// View side (px).
    pub side: usize,
    /// Forward passes: scenarios per second.
    pub forward_per_s: f64,
    /// Training steps: scenarios per second.
    pub train_per_s: f64,
}

/// Times `steps` forward passes and `steps` training steps after one warm-up each.
pub fn bench_model(
    dev: &Device,
    variant: Variant,
    batch: usize,
    views: usize,
    side: usize,
    steps: usize,
    kernels: Option<Kernels>,
) -> Result<ModelBench> {
    let kernels = kernels.unwrap_or(Kernels::default_for(variant, dev));
    let cfg = ModelConfig {
        variant,
        task: Task::Agnostic,
        height: side,
        width: side,
        hidden: 256,
    };
    let (vars, model) = fresh_with(cfg, dev, 0, kernels)?;
    let x = Tensor::rand(0f32, 1f32, (batch, views, CHANNELS, side, side), dev)?;
    let y = Tensor::zeros((batch, 1), DType::F32, dev)?;
    let mut opt = AdamW::new(
        vars.all_vars(),
        ParamsAdamW {
            lr: 1e-4,
            weight_decay: 0.0,
            ..Default::default()
        },
    )?;
    model.predict(&x)?.to_vec2::<f32>()?;
    let t = Instant::now();
    for _ in 0..steps {
        model.predict(&x)?.to_vec2::<f32>()?;
    }
    let forward_per_s = (steps * batch) as f64 / t.elapsed().as_secs_f64();
    opt.backward_step(&model.loss(&x, &y, true)?)?;
    let t = Instant::now();
    for _ in 0..steps {
        opt.backward_step(&model.loss(&x, &y, true)?)?;
    }
    let train_per_s = (steps * batch) as f64 / t.elapsed().as_secs_f64();
    Ok(ModelBench {
        variant,
        kernels: format!("{kernels:?}").to_lowercase(),
        device: if dev.is_cuda() { "cuda" } else { "cpu" }.into(),
        batch,
        views,
        side,
        forward_per_s,
        train_per_s,
    })
}
