//! One block of the small MVCNN on the CPU kernels: a 3×3 convolution, batch normalisation,
//! ReLU and 2×2 max pooling, with the variables (names, shapes) of candle's `conv2d` and
//! `batch_norm`, so checkpoints are the same files either way.

use std::sync::{Arc, Mutex};

use candle_core::{Tensor, Var};
use candle_nn::{Init, VarBuilder};

use super::conv::{Conv, Input};
use super::norm::{Mode, NormReluPool};

/// candle's `BatchNormConfig::default()` momentum, which the reference path uses.
const MOMENTUM: f64 = 0.1;

/// The block.
pub(crate) struct FastBlock {
    weight: Tensor,
    bias: Tensor,
    gamma: Tensor,
    beta: Tensor,
    running_mean: Var,
    running_var: Var,
    input: Input,
}

impl FastBlock {
    /// The block's variables under `conv` (`weight`, `bias`) and `norm` (`weight`, `bias`,
    /// `running_mean`, `running_var`), created as candle's layers create them.
    pub(crate) fn new(
        cin: usize,
        cout: usize,
        k: usize,
        conv: VarBuilder,
        norm: VarBuilder,
        input: Input,
    ) -> candle_core::Result<Self> {
        let cfg = candle_nn::Conv2dConfig {
            padding: k / 2,
            ..Default::default()
        };
        let c = candle_nn::conv2d(cin, cout, k, cfg, conv)?;
        let bias = match c.bias() {
            Some(b) => b.clone(),
            None => candle_core::bail!("conv without a bias"),
        };
        let running_mean = norm.get_with_hints(cout, "running_mean", Init::Const(0.))?;
        let running_var = norm.get_with_hints(cout, "running_var", Init::Const(1.))?;
        Ok(FastBlock {
            weight: c.weight().clone(),
            bias,
            gamma: norm.get_with_hints(cout, "weight", Init::Const(1.))?,
            beta: norm.get_with_hints(cout, "bias", Init::Const(0.))?,
            running_mean: Var::from_tensor(&running_mean)?,
            running_var: Var::from_tensor(&running_var)?,
            input,
        })
    }

    /// `[N, C, H, W]` (first block) or `[C, N, H, W]` → `[Cout, N, H/2, W/2]`; `train`
    /// normalises with the batch's statistics and updates the running ones.
    pub(crate) fn forward(&self, x: &Tensor, train: bool) -> candle_core::Result<Tensor> {
        let y = x
            .contiguous()?
            .apply_op3(&self.weight, &self.bias, Conv { input: self.input })?;
        if !train {
            let mode = Mode::Eval(
                self.running_mean.as_tensor().to_vec1()?,
                self.running_var.as_tensor().to_vec1()?,
            );
            return y.apply_op3_no_bwd(&self.gamma, &self.beta, &NormReluPool { mode });
        }
        let stats = Arc::new(Mutex::new(Vec::new()));
        let out = y.apply_op3(
            &self.gamma,
            &self.beta,
            NormReluPool {
                mode: Mode::Train(stats.clone()),
            },
        )?;
        let (_, n, h, w) = y.dims4()?;
        let m = (n * h * w) as f64;
        let stats = stats
            .lock()
            .map_err(|_| candle_core::Error::Msg("norm statistics lock poisoned".into()))?
            .clone();
        let rm: Vec<f32> = self.running_mean.as_tensor().to_vec1()?;
        let rv: Vec<f32> = self.running_var.as_tensor().to_vec1()?;
        // candle's running averages: the variance unbiased, momentum 0.1.
        let unbias = if m > 1.0 { m / (m - 1.0) } else { 1.0 };
        let (mean, var): (Vec<f32>, Vec<f32>) = stats
            .iter()
            .zip(rm.iter().zip(&rv))
            .map(|(&(mu, s2), (&a, &b))| {
                (
                    (f64::from(a) * (1.0 - MOMENTUM) + mu * MOMENTUM) as f32,
                    (f64::from(b) * (1.0 - MOMENTUM) + s2 * MOMENTUM * unbias) as f32,
                )
            })
            .unzip();
        let dev = x.device();
        self.running_mean
            .set(&Tensor::from_vec(mean, rm.len(), dev)?)?;
        self.running_var
            .set(&Tensor::from_vec(var, rv.len(), dev)?)?;
        Ok(out)
    }
}
