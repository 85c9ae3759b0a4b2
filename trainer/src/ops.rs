//! Low-level tensor operations the networks share, where candle's own are wrong or missing:
//! max pooling with a true gradient at any kernel and stride, and the losses.

use candle_core::Tensor;

use crate::error::Result;

/// Max pooling that can be trained through at any kernel and stride. candle's pooling has a
/// backward pass only when the kernel equals the stride, and AlexNet pools 3×3 windows at
/// stride 2: such a window is the union of the `k - s + 1`² windows of side `s` that start
/// inside it, so the pool is the element-wise maximum of `s`-pools of shifted views.
pub(crate) fn max_pool(x: &Tensor, k: usize, s: usize) -> candle_core::Result<Tensor> {
    if k == s {
        return pool(x, k);
    }
    let (_, _, h, w) = x.dims4()?;
    if k < s || h < k || w < k {
        return x.max_pool2d_with_stride(k, s);
    }
    let (oh, ow) = ((h - k) / s + 1, (w - k) / s + 1);
    let mut out: Option<Tensor> = None;
    for a in 0..=(k - s) {
        for b in 0..=(k - s) {
            let part = x.narrow(2, a, oh * s)?.narrow(3, b, ow * s);
            let part = pool(&part?, s)?;
            out = Some(match out {
                None => part,
                Some(m) => m.maximum(&part)?,
            });
        }
    }
    out.map_or_else(|| x.max_pool2d_with_stride(k, s), Ok)
}

/// `s×s` max pooling at stride `s` (odd edges dropped, as candle's), as a reshape and two
/// maxima, so its gradient is the true one: candle 0.11.1's `max_pool2d` backward scales a
/// window's gradient by the mean of its max mask, so a unique maximum gets a quarter of it
/// at `s = 2` (test `candles_max_pool_backward_quarters_a_unique_maximum`).
pub(crate) fn pool(x: &Tensor, s: usize) -> candle_core::Result<Tensor> {
    let (n, c, h, w) = x.dims4()?;
    let (oh, ow) = (h / s, w / s);
    x.narrow(2, 0, oh * s)?
        .narrow(3, 0, ow * s)?
        .reshape((n, c, oh, s, ow, s))?
        .max(5)?
        .max(3)
}

/// Mean binary cross-entropy on logits (thesis eq. 4.1/4.2), in the form that never takes the
/// log of 0: `max(x, 0) − x·y + log(1 + e^−|x|)`.
///
/// Kept by hand, because it is safer: candle 0.11.1's
/// [`candle_nn::loss::binary_cross_entropy_with_logit`] takes the log of the sigmoid and of one
/// minus it, so a logit whose sigmoid rounds to 1 or 0 in f32 makes the loss infinite or NaN
/// (test `the_hand_written_bce_stays_finite_where_candles_does_not`). Speed is no reason
/// either way: the two take the same time within noise (`cargo run -p farm-trainer --example
/// candle_ops`; docs/benchmarks.md "Training the MVCNN").
pub fn bce_with_logits(logits: &Tensor, targets: &Tensor) -> Result<Tensor> {
    let softplus = logits.abs()?.neg()?.exp()?.affine(1.0, 1.0)?.log()?;
    let l = ((logits.relu()? - (logits * targets)?)? + softplus)?;
    Ok(l.mean_all()?)
}

/// Mean Huber (smooth L1, δ = 1) loss (thesis eq. 4.3): `0.5·d²` where `|d| ≤ 1`, `|d| − 0.5`
/// outside — candle's [`candle_nn::loss::huber`]. It replaced a hand-written
/// `0.5·min(|d|, 1)² + (|d| − min(|d|, 1))`, and matches it: the same bits inside δ (where a
/// sigmoid in [0, 1] against a target in [0, 1] always falls), within float rounding outside;
/// gradients within float rounding, except at an exact tie of prediction and target, where
/// the hand-written clamp's tie gave 0.5 / N instead of the true 0 (in training such a tie is
/// almost only a sigmoid saturated at a label of 0 or 1, whose backward multiplies by 0); test
/// `candles_huber_matches_the_hand_written_one_and_its_gradient`. It is also faster (fewer
/// ops, and no clamp whose backward builds masks; `cargo run -p farm-trainer --example
/// candle_ops`, docs/benchmarks.md "Training the MVCNN").
pub fn huber(pred: &Tensor, targets: &Tensor) -> Result<Tensor> {
    Ok(candle_nn::loss::huber(pred, targets, 1.0)?)
}
