//! The small model's CPU kernels against candle's own ops, on one set of variables: forward
//! outputs in training and evaluation, the running statistics, and the gradient of every
//! variable and of the input — so every layer kind (convolution from `[N, C, H, W]` and from
//! the channel-major layout, normalisation, ReLU, pooling, view pooling, the dense layers) is
//! checked forward and backward.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::{VarBuilder, VarMap};
use farm_trainer::model::{Kernels, ModelConfig, Mvcnn, Task, Variant};
use farm_trainer::CHANNELS;

/// Largest difference relative to the largest magnitude of the reference.
fn rel_diff(a: &Tensor, b: &Tensor) -> f32 {
    let a: Vec<f32> = a.flatten_all().unwrap().to_vec1().unwrap();
    let b: Vec<f32> = b.flatten_all().unwrap().to_vec1().unwrap();
    assert_eq!(a.len(), b.len());
    let scale = b.iter().fold(0f32, |m, v| m.max(v.abs())).max(1e-12);
    a.iter()
        .zip(&b)
        .fold(0f32, |m, (x, y)| m.max((x - y).abs()))
        / scale
}

/// Forward outputs agree to this fraction of their largest magnitude: float rounding of sums
/// taken in another order (f32 matrix products over up to 576 terms).
const FORWARD_TOL: f32 = 1e-4;
/// Gradients agree to this fraction of their largest magnitude. Beyond the rounding of sums
/// taken in another order, ReLU and max pooling are discontinuous: a value within rounding of
/// 0 before the ReLU, or two values of a window within rounding of each other, route one
/// element's gradient differently on the two paths (seen: 0.5 % on a batch-norm shift in one
/// random draw of twelve), so the bound is 1 %, while a wrong kernel is off by 100 % or more.
const GRAD_TOL: f32 = 1e-2;

/// Uniform values in `[lo, hi)` from the farm's own seeded stream (candle's CPU generator
/// cannot be seeded), so every run draws the same inputs.
fn uniform(shape: &[usize], lo: f32, hi: f32, seed: u64) -> Tensor {
    let n: usize = shape.iter().product();
    let mut rng = farm_schemas::rng::Stream::from_words(&[seed, 0x6b65726e]);
    let v: Vec<f32> = (0..n)
        .map(|_| lo + (hi - lo) * rng.uniform() as f32)
        .collect();
    Tensor::from_vec(v, shape, &Device::Cpu).unwrap()
}

fn pair(task: Task, side: usize) -> (VarMap, Mvcnn, Mvcnn) {
    let dev = Device::Cpu;
    let cfg = ModelConfig {
        variant: Variant::Small,
        task,
        height: side,
        width: side,
        hidden: 32,
    };
    let vars = VarMap::new();
    let vb = VarBuilder::from_varmap(&vars, DType::F32, &dev);
    let fast = Mvcnn::with_kernels(cfg.clone(), vb.clone(), Kernels::Fast).unwrap();
    let reference = Mvcnn::with_kernels(cfg, vb, Kernels::Candle).unwrap();
    // The same He-normal start the trainer uses, then non-trivial normalisation parameters so
    // scale, shift and running statistics all matter.
    let (seeded, _) = farm_trainer::model::fresh(fast.config().clone(), &dev, 7).unwrap();
    {
        let src = seeded.data().lock().unwrap();
        let dst = vars.data().lock().unwrap();
        for (name, var) in dst.iter() {
            let mut t = src[name].as_tensor().clone();
            if name.contains(".bn") {
                let noise = uniform(t.dims(), -0.3, 0.3, name.len() as u64);
                t = (t + noise).unwrap().abs().unwrap();
            }
            var.set(&t).unwrap();
        }
    }
    (vars, fast, reference)
}

fn input(b: usize, v: usize, side: usize) -> Var {
    Var::from_tensor(&uniform(&[b, v, CHANNELS, side, side], -1.0, 1.0, 1)).unwrap()
}

fn targets(task: Task, b: usize) -> Tensor {
    uniform(&[b, task.outputs()], 0.0, 1.0, 2).round().unwrap()
}

#[test]
fn the_fast_kernels_compute_candles_forward_in_evaluation_and_training() {
    // 64 px (the shipped size) and 96 px (odd sizes after the third pooling: 3×3 → 1×1).
    for side in [64, 96] {
        let (vars, fast, reference) = pair(Task::Directions, side);
        let x = input(4, 3, side);
        let a = fast.forward(x.as_tensor(), false).unwrap();
        let b = reference.forward(x.as_tensor(), false).unwrap();
        let d = rel_diff(&a, &b);
        assert!(d < FORWARD_TOL, "{side} px, evaluation: {d}");
        // Training forwards: batch statistics, the same dropout masks.
        let before: Vec<f32> = running(&vars);
        fast.seed_dropout(5);
        let a = fast.forward(x.as_tensor(), true).unwrap();
        let after_fast = running(&vars);
        restore_running(&vars, &before);
        reference.seed_dropout(5);
        let b = reference.forward(x.as_tensor(), true).unwrap();
        let after_ref = running(&vars);
        let d = rel_diff(&a, &b);
        assert!(d < FORWARD_TOL, "{side} px, training: {d}");
        assert_ne!(
            before, after_fast,
            "a training pass moves the running statistics"
        );
        for (i, (x, y)) in after_fast.iter().zip(&after_ref).enumerate() {
            assert!(
                (x - y).abs() <= 1e-4 * y.abs().max(1.0),
                "running stat {i}: {x} against {y}"
            );
        }
    }
}

fn running(vars: &VarMap) -> Vec<f32> {
    let data = vars.data().lock().unwrap();
    let mut names: Vec<&String> = data.keys().filter(|k| k.contains("running")).collect();
    names.sort();
    names
        .into_iter()
        .flat_map(|n| data[n].as_tensor().to_vec1::<f32>().unwrap())
        .collect()
}

fn restore_running(vars: &VarMap, values: &[f32]) {
    let data = vars.data().lock().unwrap();
    let mut names: Vec<&String> = data.keys().filter(|k| k.contains("running")).collect();
    names.sort();
    let mut at = 0;
    for n in names {
        let v = &data[n];
        let len = v.elem_count();
        v.set(&Tensor::from_slice(&values[at..at + len], len, &Device::Cpu).unwrap())
            .unwrap();
        at += len;
    }
}

#[test]
fn the_fast_kernels_give_candles_gradients_for_every_variable_and_the_input() {
    for task in [Task::Agnostic, Task::Directions, Task::DirectionsContinuous] {
        let side = 64;
        let (vars, fast, reference) = pair(task, side);
        let x = input(6, 3, side);
        let y = targets(task, 6);
        let grads = |m: &Mvcnn| {
            m.seed_dropout(11);
            m.loss(x.as_tensor(), &y, true).unwrap().backward().unwrap()
        };
        let before = running(&vars);
        let ga = grads(&fast);
        restore_running(&vars, &before);
        let gb = grads(&reference);
        let data = vars.data().lock().unwrap();
        let mut checked = 0;
        for (name, var) in data.iter() {
            if name.contains("running") {
                continue;
            }
            let a = ga.get(var.as_tensor());
            let b = gb.get(var.as_tensor());
            let (Some(a), Some(b)) = (a, b) else {
                panic!("{task:?}: {name} has a gradient on one path only");
            };
            // A convolution's bias before batch normalisation has a true gradient of 0: both
            // paths give float noise, so it is compared in absolute terms.
            if name.starts_with("features.") && !name.contains(".bn") && name.ends_with(".bias") {
                let m = a
                    .abs()
                    .unwrap()
                    .max_all()
                    .unwrap()
                    .to_scalar::<f32>()
                    .unwrap();
                assert!(m < 1e-4, "{task:?}: {name} gradient {m}");
            } else {
                let d = rel_diff(a, b);
                assert!(d < GRAD_TOL, "{task:?}: {name} gradient differs by {d}");
            }
            checked += 1;
        }
        assert_eq!(checked, 4 * 4 + 4, "every trained variable");
        let d = rel_diff(
            ga.get(x.as_tensor()).unwrap(),
            gb.get(x.as_tensor()).unwrap(),
        );
        assert!(d < GRAD_TOL, "{task:?}: input gradient differs by {d}");
    }
}

#[test]
fn the_fast_kernels_refuse_what_they_do_not_run() {
    let cfg = ModelConfig {
        variant: Variant::Alexnet,
        task: Task::Agnostic,
        height: 224,
        width: 224,
        hidden: 16,
    };
    let vars = VarMap::new();
    let vb = VarBuilder::from_varmap(&vars, DType::F32, &Device::Cpu);
    let err = Mvcnn::with_kernels(cfg, vb, Kernels::Fast)
        .err()
        .expect("alexnet on the fast kernels is refused");
    assert!(err.to_string().contains("kernels"), "{err}");
    assert_eq!(
        Kernels::default_for(Variant::Small, &Device::Cpu),
        Kernels::Fast
    );
    assert_eq!(
        Kernels::default_for(Variant::Alexnet, &Device::Cpu),
        Kernels::Candle
    );
}
