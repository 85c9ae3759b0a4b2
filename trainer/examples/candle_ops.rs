//! Times the trainer's hand-written tensor functions against candle's own ops (issue 17):
//! space-to-depth against `candle_nn::ops::pixel_unshuffle`, the Huber loss against
//! `candle_nn::loss::huber`, and the binary cross-entropy against
//! `candle_nn::loss::binary_cross_entropy_with_logit`, each forward and backward, on the
//! shapes of a training step (32 scenarios × 3 views of 64 px; heads of 1 and 5 outputs).
//!
//! `cargo run -p farm-trainer --example candle_ops` (a measurement, not a test; the dev profile
//! builds candle at opt-level 3, and the time is spent in candle).

use std::time::Instant;

use candle_core::{Device, Result, Tensor, Var};

/// The space-to-depth the model computed by hand before candle's pixel unshuffle.
fn space_to_depth_by_hand(x: &Tensor) -> Result<Tensor> {
    let (n, c, h, w) = x.dims4()?;
    x.reshape((n, c, h / 2, 2, w / 2, 2))?
        .permute((0, 1, 3, 5, 2, 4))?
        .reshape((n, 4 * c, h / 2, w / 2))
}

/// The Huber loss as written by hand before candle's.
fn huber_by_hand(pred: &Tensor, targets: &Tensor) -> Result<Tensor> {
    let d = (pred - targets)?.abs()?;
    let m = d.clamp(0f32, 1f32)?;
    ((m.sqr()? * 0.5)? + (d - &m)?)?.mean_all()
}

/// Median microseconds of one call of `f` (forward and backward) over `reps` runs after two
/// warm-ups.
fn median(reps: usize, f: &mut impl FnMut() -> Result<()>) -> Result<f64> {
    f()?;
    f()?;
    let mut us = Vec::with_capacity(reps);
    for _ in 0..reps {
        let t = Instant::now();
        f()?;
        us.push(t.elapsed().as_secs_f64() * 1e6);
    }
    us.sort_by(f64::total_cmp);
    Ok(us[reps / 2])
}

/// The two medians of `a` and `b`, each the lower of two rounds timed A, B, B, A (so neither
/// gains from going first on a machine shared with other work).
fn time(
    reps: usize,
    mut a: impl FnMut() -> Result<()>,
    mut b: impl FnMut() -> Result<()>,
) -> Result<(f64, f64)> {
    let a1 = median(reps, &mut a)?;
    let b1 = median(reps, &mut b)?;
    let b2 = median(reps, &mut b)?;
    let a2 = median(reps, &mut a)?;
    Ok((a1.min(a2), b1.min(b2)))
}

fn main() -> Result<()> {
    // As `farm train` and `farm bench train` run (the `farm` binary's `tune_allocator`).
    // SAFETY: `mallopt` takes two integers and changes only when freed memory is returned.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
    }
    let dev = Device::Cpu;
    println!("| op (forward + backward) | shape | hand-written µs | candle µs |");
    println!("|---|---|---|---|");

    let x = Var::rand(0f32, 1f32, (96, 5, 64, 64), &dev)?;
    let s2d = |f: fn(&Tensor) -> Result<Tensor>| {
        let x = x.clone();
        move || -> Result<()> {
            let y = f(x.as_tensor())?;
            // Backward through a consumer that needs the layout made contiguous, as the
            // first convolution does.
            std::hint::black_box(y.sqr()?.sum_all()?.backward()?);
            Ok(())
        }
    };
    let (hand, candle) = time(
        21,
        s2d(space_to_depth_by_hand),
        s2d(|x| candle_nn::ops::pixel_unshuffle(x, 2)),
    )?;
    println!("| space-to-depth | 96×5×64×64 | {hand:.0} | {candle:.0} |");

    for k in [5usize, 1] {
        let pred = Var::rand(0f32, 1f32, (32, k), &dev)?;
        let targets = Tensor::rand(0f32, 1f32, (32, k), &dev)?;
        let loss = |f: fn(&Tensor, &Tensor) -> Result<Tensor>| {
            let (pred, targets) = (pred.clone(), targets.clone());
            move || -> Result<()> {
                std::hint::black_box(f(pred.as_tensor(), &targets)?.backward()?);
                Ok(())
            }
        };
        if k == 5 {
            let (hand, candle) = time(
                2001,
                loss(huber_by_hand),
                loss(|p, t| candle_nn::loss::huber(p, t, 1.0)),
            )?;
            println!("| Huber | 32×{k} | {hand:.1} | {candle:.1} |");
        }
        let (hand, candle) = time(
            2001,
            loss(|p, t| {
                farm_trainer::model::bce_with_logits(p, t)
                    .map_err(|e| candle_core::Error::Msg(e.to_string()))
            }),
            loss(candle_nn::loss::binary_cross_entropy_with_logit),
        )?;
        println!("| BCE with logits | 32×{k} | {hand:.1} | {candle:.1} |");
    }

    println!("\n| BCE at logit, label | hand-written | candle |\n|---|---|---|");
    for (x, y) in [(80f32, 0f32), (-120.0, 1.0), (-120.0, 0.0)] {
        let (x1, y1) = (Tensor::new(&[[x]], &dev)?, Tensor::new(&[[y]], &dev)?);
        let hand = farm_trainer::model::bce_with_logits(&x1, &y1)
            .map_err(|e| candle_core::Error::Msg(e.to_string()))?
            .to_scalar::<f32>()?;
        let candle =
            candle_nn::loss::binary_cross_entropy_with_logit(&x1, &y1)?.to_scalar::<f32>()?;
        println!("| {x}, {y} | {hand} | {candle} |");
    }
    Ok(())
}
