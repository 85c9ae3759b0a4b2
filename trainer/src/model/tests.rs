//! Tests of `model`.

use candle_nn::{AdamW, Optimizer, ParamsAdamW};

use super::*;
use crate::ops::pool;

#[test]
fn the_overlapping_pool_is_candles_pool_and_trains() {
    let dev = Device::Cpu;
    for (h, w) in [(13, 13), (27, 20), (55, 55)] {
        let x = Tensor::randn(0f32, 1.0, (2, 3, h, w), &dev).unwrap();
        let ours = max_pool(&x, 3, 2).unwrap();
        let theirs = x.max_pool2d_with_stride(3, 2).unwrap();
        assert_eq!(ours.dims(), theirs.dims());
        let diff = (ours - theirs).unwrap().abs().unwrap().max_all().unwrap();
        assert_eq!(diff.to_scalar::<f32>().unwrap(), 0.0, "{h}×{w}");
    }
    let v = candle_core::Var::randn(0f32, 1.0, (1, 2, 9, 9), &dev).unwrap();
    let grads = max_pool(v.as_tensor(), 3, 2)
        .unwrap()
        .sum_all()
        .unwrap()
        .backward();
    let g = grads
        .unwrap()
        .get(v.as_tensor())
        .unwrap()
        .sum_all()
        .unwrap();
    assert!(
        g.to_scalar::<f32>().unwrap() > 0.0,
        "a gradient reaches the input"
    );
}

#[test]
fn candles_max_pool_backward_quarters_a_unique_maximum() {
    let dev = Device::Cpu;
    let v = candle_core::Var::new(&[[[[1f32, 2.0], [3.0, 4.0]]]], &dev).unwrap();
    let grad = |y: Tensor| {
        let g = y.sum_all().unwrap().backward().unwrap();
        values(g.get(v.as_tensor()).unwrap())
    };
    assert_eq!(
        grad(v.as_tensor().max_pool2d(2).unwrap()),
        [0.0, 0.0, 0.0, 0.25]
    );
    assert_eq!(grad(pool(v.as_tensor(), 2).unwrap()), [0.0, 0.0, 0.0, 1.0]);
    // Same forward, odd edges dropped as candle drops them.
    let x = Tensor::randn(0f32, 1.0, (2, 3, 7, 6), &dev).unwrap();
    assert_eq!(
        values(&pool(&x, 2).unwrap()),
        values(&x.max_pool2d(2).unwrap())
    );
}

fn cfg(task: Task) -> ModelConfig {
    ModelConfig {
        variant: Variant::Small,
        task,
        height: 32,
        width: 32,
        hidden: 16,
    }
}

#[test]
fn space_to_depth_moves_every_pixel_to_its_channel() {
    let dev = Device::Cpu;
    let (n, c, h, w) = (2, 3, 4, 6);
    let x = Tensor::arange(0f32, (n * c * h * w) as f32, &dev)
        .unwrap()
        .reshape((n, c, h, w))
        .unwrap();
    let y = run_layers(&[Layer::SpaceToDepth], &x, false).unwrap();
    assert_eq!(y.dims(), &[n, 4 * c * (h / 2) * (w / 2)]);
    let (xv, yv) = (
        x.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
        y.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
    );
    let (h2, w2) = (h / 2, w / 2);
    let mut seen = vec![false; xv.len()];
    for ni in 0..n {
        for ci in 0..c {
            for yi in 0..h {
                for xi in 0..w {
                    let src = ((ni * c + ci) * h + yi) * w + xi;
                    let ch = ci * 4 + (yi % 2) * 2 + xi % 2;
                    let dst = ((ni * 4 * c + ch) * h2 + yi / 2) * w2 + xi / 2;
                    assert_eq!(yv[dst], xv[src], "pixel ({ni},{ci},{yi},{xi})");
                    seen[dst] = true;
                }
            }
        }
    }
    assert!(
        seen.iter().all(|&s| s),
        "lossless: every output is some pixel"
    );
}

/// The space-to-depth this layer computed by hand before candle's pixel unshuffle.
fn space_to_depth_by_hand(x: &Tensor) -> candle_core::Result<Tensor> {
    let (n, c, h, w) = x.dims4()?;
    x.reshape((n, c, h / 2, 2, w / 2, 2))?
        .permute((0, 1, 3, 5, 2, 4))?
        .reshape((n, 4 * c, h / 2, w / 2))
}

/// The Huber loss as written by hand before candle's.
fn huber_by_hand(pred: &Tensor, targets: &Tensor) -> candle_core::Result<Tensor> {
    let d = (pred - targets)?.abs()?;
    let m = d.clamp(0f32, 1f32)?;
    ((m.sqr()? * 0.5)? + (d - &m)?)?.mean_all()
}

fn values(t: &Tensor) -> Vec<f32> {
    t.flatten_all().unwrap().to_vec1::<f32>().unwrap()
}

#[test]
fn candles_pixel_unshuffle_is_the_hand_written_space_to_depth_and_its_gradient() {
    let dev = Device::Cpu;
    let x = candle_core::Var::rand(-1f32, 1f32, (3, CHANNELS, 8, 6), &dev).unwrap();
    // A random upstream gradient, so every position's gradient is told apart.
    let up = Tensor::rand(-1f32, 1f32, (3, 4 * CHANNELS, 4, 3), &dev).unwrap();
    let by_hand = space_to_depth_by_hand(x.as_tensor()).unwrap();
    let candle = run_layers(&[Layer::SpaceToDepth], x.as_tensor(), false)
        .unwrap()
        .reshape(by_hand.dims())
        .unwrap();
    assert_eq!(values(&candle), values(&by_hand), "same bits");
    let grad = |y: &Tensor| {
        let g = (y * &up).unwrap().sum_all().unwrap().backward().unwrap();
        values(g.get(x.as_tensor()).unwrap())
    };
    assert_eq!(grad(&candle), grad(&by_hand), "same gradient bits");
}

#[test]
fn candles_huber_matches_the_hand_written_one_and_its_gradient() {
    let dev = Device::Cpu;
    // Predictions and targets in [0, 1] (every training batch: a sigmoid against labels in
    // [0, 1]), then differences up to 4 to reach the linear part.
    for (lo, hi) in [(0f32, 1f32), (-2f32, 2f32)] {
        let pred = candle_core::Var::rand(lo, hi, (64, 5), &dev).unwrap();
        let targets = Tensor::rand(lo, hi, (64, 5), &dev).unwrap();
        let a = huber(pred.as_tensor(), &targets).unwrap();
        let b = huber_by_hand(pred.as_tensor(), &targets).unwrap();
        let (va, vb) = (a.to_scalar::<f32>().unwrap(), b.to_scalar::<f32>().unwrap());
        if hi <= 1.0 {
            assert_eq!(va, vb, "inside δ the two are the same bits");
        } else {
            assert!((va - vb).abs() <= 1e-6 * vb.abs(), "{va} against {vb}");
        }
        let ga = values(a.backward().unwrap().get(pred.as_tensor()).unwrap());
        let gb = values(b.backward().unwrap().get(pred.as_tensor()).unwrap());
        for (x, y) in ga.iter().zip(&gb) {
            // d / N with N = 320: float rounding of the hand-written sum only.
            assert!((x - y).abs() <= 1e-8, "gradient {x} against {y}");
        }
    }
    // Where prediction equals target candle's gradient is 0, the hand-written one's 0.5 / N
    // (the clamp's tie at 0 splits its gradient in half).
    let pred = candle_core::Var::new(&[[0.25f32, 1.0]], &dev).unwrap();
    let targets = Tensor::new(&[[0.5f32, 1.0]], &dev).unwrap();
    let g = huber(pred.as_tensor(), &targets)
        .unwrap()
        .backward()
        .unwrap();
    assert_eq!(values(g.get(pred.as_tensor()).unwrap()), [-0.125, 0.0]);
    let g = huber_by_hand(pred.as_tensor(), &targets)
        .unwrap()
        .backward()
        .unwrap();
    assert_eq!(values(g.get(pred.as_tensor()).unwrap()), [-0.125, 0.25]);
}

#[test]
fn the_hand_written_bce_stays_finite_where_candles_does_not() {
    let dev = Device::Cpu;
    let t = |v: &[f32]| Tensor::from_slice(v, (v.len(), 1), &dev).unwrap();
    let scalar = |l: Tensor| l.to_scalar::<f32>().unwrap();
    // Moderate logits: the same loss up to float rounding.
    let logits = Tensor::rand(-6f32, 6f32, (64, 5), &dev).unwrap();
    let labels = Tensor::rand(0f32, 1f32, (64, 5), &dev)
        .unwrap()
        .round()
        .unwrap();
    let ours = scalar(bce_with_logits(&logits, &labels).unwrap());
    let theirs =
        scalar(candle_nn::loss::binary_cross_entropy_with_logit(&logits, &labels).unwrap());
    assert!(
        (ours - theirs).abs() <= 1e-5 * ours,
        "{ours} against {theirs}"
    );
    // candle's takes the log of a sigmoid that rounds to 1 (logit 80) or 0 (logit −120).
    for (x, y) in [(80f32, 0f32), (-120.0, 1.0), (-120.0, 0.0)] {
        let ours = scalar(bce_with_logits(&t(&[x]), &t(&[y])).unwrap());
        let theirs =
            scalar(candle_nn::loss::binary_cross_entropy_with_logit(&t(&[x]), &t(&[y])).unwrap());
        assert!(ours.is_finite(), "logit {x}, label {y}: {ours}");
        assert!(
            !theirs.is_finite(),
            "logit {x}, label {y}: candle gave {theirs}"
        );
    }
}

#[test]
fn im2col_convolution_equals_candles_conv2d() {
    let dev = Device::Cpu;
    let vars = VarMap::new();
    let vb = VarBuilder::from_varmap(&vars, DType::F32, &dev);
    let conv = conv2d(
        5,
        7,
        3,
        Conv2dConfig {
            padding: 1,
            ..Default::default()
        },
        vb,
    )
    .unwrap();
    let x = Tensor::rand(-1f32, 1f32, (2, 5, 9, 11), &dev).unwrap();
    let a = conv.forward(&x).unwrap();
    let b = Im2col::new(&conv, 3, 1).unwrap().forward(&x).unwrap();
    assert_eq!(a.dims(), b.dims());
    let diff = (a - b)
        .unwrap()
        .abs()
        .unwrap()
        .max_all()
        .unwrap()
        .to_scalar::<f32>()
        .unwrap();
    assert!(diff < 1e-4, "largest difference {diff}");
}

#[test]
fn one_training_step_changes_every_weight_and_the_loss_is_finite() {
    let dev = Device::Cpu;
    for task in [Task::Agnostic, Task::Directions, Task::DirectionsContinuous] {
        let (vars, model) = fresh(cfg(task), &dev, 3).unwrap();
        let before: Vec<(String, Vec<f32>)> = {
            let data = vars.data().lock().unwrap();
            data.iter()
                .map(|(k, v)| (k.clone(), v.flatten_all().unwrap().to_vec1().unwrap()))
                .collect()
        };
        let x = Tensor::rand(0f32, 1f32, (4, 3, CHANNELS, 32, 32), &dev).unwrap();
        let y = Tensor::from_vec(
            (0..4 * task.outputs())
                .map(|i| (i % 2) as f32)
                .collect::<Vec<_>>(),
            (4, task.outputs()),
            &dev,
        )
        .unwrap();
        let mut opt = AdamW::new(
            vars.all_vars(),
            ParamsAdamW {
                lr: 1e-3,
                weight_decay: 0.0,
                ..Default::default()
            },
        )
        .unwrap();
        let loss = model.loss(&x, &y, true).unwrap();
        assert!(loss.to_scalar::<f32>().unwrap().is_finite());
        opt.backward_step(&loss).unwrap();
        // Running statistics are not trained: they reach the variables through store_stats.
        model.store_stats(&vars).unwrap();
        let data = vars.data().lock().unwrap();
        for (name, old) in before {
            let new: Vec<f32> = data[&name].flatten_all().unwrap().to_vec1().unwrap();
            assert!(
                old.iter().zip(&new).any(|(a, b)| a != b),
                "{task:?}: {name} did not change"
            );
        }
    }
}

#[test]
fn the_same_seed_gives_the_same_weights_and_another_seed_does_not() {
    let dev = Device::Cpu;
    let w = |seed| {
        let (vars, _) = fresh(cfg(Task::Agnostic), &dev, seed).unwrap();
        let data = vars.data().lock().unwrap();
        data["fc.weight"]
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap()
    };
    assert_eq!(w(1), w(1));
    assert_ne!(w(1), w(2));
}

#[test]
fn losses_match_hand_computed_values() {
    let dev = Device::Cpu;
    let t = |v: &[f32]| Tensor::from_slice(v, (v.len(), 1), &dev).unwrap();
    // BCE of logit 0 is ln 2 whatever the label; of logit 2 with label 1, ln(1 + e^-2).
    let l = bce_with_logits(&t(&[0.0, 0.0, 2.0]), &t(&[1.0, 0.0, 1.0])).unwrap();
    let want = (2.0 * 2f32.ln() + (1.0 + (-2f32).exp()).ln()) / 3.0;
    assert!((l.to_scalar::<f32>().unwrap() - want).abs() < 1e-6);
    // A huge logit does not overflow.
    let l = bce_with_logits(&t(&[80.0]), &t(&[0.0])).unwrap();
    assert!((l.to_scalar::<f32>().unwrap() - 80.0).abs() < 1e-3);
    // Huber: 0.5·0.5² inside, |2| − 0.5 outside.
    let h = huber(&t(&[0.5, 3.0]), &t(&[0.0, 1.0])).unwrap();
    assert!((h.to_scalar::<f32>().unwrap() - (0.125 + 1.5) / 2.0).abs() < 1e-6);
}
