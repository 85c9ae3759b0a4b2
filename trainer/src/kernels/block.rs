//! One block of the small MVCNN on the CPU kernels, as one candle custom op: a 3×3
//! convolution, batch normalisation, ReLU and 2×2 max pooling. One op, so the convolution's
//! output and its gradient stay inside it (candle would otherwise allocate, zero and add each
//! into its gradient store). The variables are candle's `conv2d` and `batch_norm` ones (names,
//! shapes), so checkpoints are the same files either way.

use std::sync::{Arc, Mutex};

use candle_core::{CpuStorage, CustomOp3, Layout, Shape, Tensor, Var};
use candle_nn::{Init, VarBuilder};

use super::conv;
use super::norm::{self, Stats};
use super::{slice, with_data};

/// candle's `BatchNormConfig::default()` momentum, which the reference path uses.
const MOMENTUM: f64 = 0.1;

/// What a training forward leaves for its backward: the convolution's output and the batch
/// statistics.
#[derive(Default)]
struct Saved {
    y: Option<Vec<f32>>,
    stats: Stats,
}

/// The op: `(x, weight [Cout, C, k, k], bias ‖ γ ‖ β [3·Cout])` → `[Cout, N, H/2, W/2]`.
struct BlockOp {
    /// Training: where the forward leaves what the backward needs.
    saved: Option<Arc<Mutex<Saved>>>,
    /// Evaluation: the running mean and variance.
    running: Option<(Vec<f32>, Vec<f32>)>,
}

impl BlockOp {
    fn geos(&self, x: &[usize], w: &[usize]) -> candle_core::Result<(conv::Geo, norm::Geo, usize)> {
        let [cout, cin, k, k2] = w else {
            candle_core::bail!("block weight: expected 4 dimensions, got {w:?}");
        };
        if k != k2 {
            candle_core::bail!("block weight: square kernels only, got {k}×{k2}");
        }
        let g = conv::Geo::new(x, *k)?;
        if g.c != *cin {
            candle_core::bail!("block: input of {} channels, weight {w:?}", g.c);
        }
        let ng = norm::Geo::new(&[*cout, g.n, g.h, g.w])?;
        Ok((g, ng, *cout))
    }
}

fn lock(saved: &Mutex<Saved>) -> candle_core::Result<std::sync::MutexGuard<'_, Saved>> {
    saved
        .lock()
        .map_err(|_| candle_core::Error::Msg("block state lock poisoned".into()))
}

impl CustomOp3 for BlockOp {
    fn name(&self) -> &'static str {
        "farm-conv-norm-relu-pool"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (g, ng, cout) = self.geos(l1.dims(), l2.dims())?;
        if l3.dims() != [3 * cout] {
            candle_core::bail!("block: parameters {:?}, expected [{}]", l3.dims(), 3 * cout);
        }
        let x = slice(s1, l1, "block input")?;
        let weight = slice(s2, l2, "block weight")?;
        let params = slice(s3, l3, "block parameters")?;
        let (bias, rest) = params.split_at(cout);
        let (gamma, beta) = rest.split_at(cout);
        let y = conv::forward(x, g, weight, bias, cout);
        let running = self
            .running
            .as_ref()
            .map(|(m, v)| (m.as_slice(), v.as_slice()));
        let (out, stats) = norm::forward(&y, ng, gamma, beta, running);
        if let Some(saved) = &self.saved {
            let mut s = lock(saved)?;
            s.y = Some(y);
            s.stats = stats;
        }
        Ok((CpuStorage::F32(out), Shape::from(ng.out_dims())))
    }

    fn bwd(
        &self,
        x: &Tensor,
        weight: &Tensor,
        params: &Tensor,
        _res: &Tensor,
        dout: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let Some(saved) = &self.saved else {
            candle_core::bail!("block: no backward pass in evaluation mode");
        };
        let (g, ng, cout) = self.geos(x.dims(), weight.dims())?;
        let (y, stats) = {
            let mut s = lock(saved)?;
            match s.y.take() {
                Some(y) => (y, std::mem::take(&mut s.stats)),
                None => candle_core::bail!("block: one backward pass per forward pass"),
            }
        };
        let want_dx = x.track_op();
        let (dx, dw, dparams) = with_data(x, "block input", |xs| {
            with_data(weight, "block weight", |ws| {
                with_data(params, "block parameters", |ps| {
                    with_data(dout, "block gradient", |ds| {
                        let (gamma, beta) = ps[cout..].split_at(cout);
                        let (dy, dgamma, dbeta) = norm::backward(&y, ng, gamma, beta, &stats, ds);
                        drop(y);
                        let (dw, db, dx) = conv::backward(xs, g, ws, &dy, cout, want_dx);
                        let mut dp = db;
                        dp.extend_from_slice(&dgamma);
                        dp.extend_from_slice(&dbeta);
                        Ok((dx, dw, dp))
                    })
                })
            })
        })?;
        let dev = x.device();
        Ok((
            dx.map(|d| Tensor::from_vec(d, x.shape(), dev))
                .transpose()?,
            Some(Tensor::from_vec(dw, weight.shape(), dev)?),
            Some(Tensor::from_vec(dparams, 3 * cout, dev)?),
        ))
    }
}

/// The block's variables.
pub(crate) struct FastBlock {
    weight: Tensor,
    bias: Tensor,
    gamma: Tensor,
    beta: Tensor,
    running_mean: Var,
    running_var: Var,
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
        })
    }

    /// `[C, N, H, W]` → `[Cout, N, H/2, W/2]`; `train`
    /// normalises with the batch's statistics and updates the running ones.
    pub(crate) fn forward(&self, x: &Tensor, train: bool) -> candle_core::Result<Tensor> {
        let x = x.contiguous()?;
        let params = Tensor::cat(&[&self.bias, &self.gamma, &self.beta], 0)?;
        if !train {
            let op = BlockOp {
                saved: None,
                running: Some((
                    self.running_mean.as_tensor().to_vec1()?,
                    self.running_var.as_tensor().to_vec1()?,
                )),
            };
            return x.apply_op3_no_bwd(&self.weight, &params, &op);
        }
        let saved = Arc::new(Mutex::new(Saved::default()));
        let out = x.apply_op3(
            &self.weight,
            &params,
            BlockOp {
                saved: Some(saved.clone()),
                running: None,
            },
        )?;
        // The convolution keeps the input's height and width (stride 1, same padding).
        let (_, n, _, _) = out.dims4()?;
        let (h, w) = (x.dims()[2], x.dims()[3]);
        let m = (n * h * w) as f64;
        let stats = lock(&saved)?.stats.clone();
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
