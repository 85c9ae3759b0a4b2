//! Training runs: stream the train split through the [`Loader`], step Adam, evaluate on the
//! validation split after every epoch, keep the best model (thesis §4.2: best weighted F1 for
//! the agnostic task, lowest Hamming loss for directions, lowest MSE for continuous labels),
//! and leave a run directory a user can read: `config.json`, `metrics.csv`, `curves.png`,
//! `model.safetensors` (best) and `last.safetensors`.
//!
//! Owns the epoch loop and [`Progress`]; what a run is (settings, `config.json`, rows of
//! `metrics.csv`, model selection, opening a split) is [`crate::run`]'s, its files
//! [`crate::run_dir`]'s.

use std::sync::mpsc;
use std::time::Instant;

use candle_core::Device;
use candle_nn::{AdamW, Optimizer};

use crate::batch::{
    borderline, multi_view_rows, predict_rows, sample_target, single_view_rows, stack, target,
    Batch,
};
use crate::error::{Result, TrainerError};
use crate::loader::{EpochIter, Loader};
use crate::metrics::{report, Report};
use crate::model::{fresh, ModelConfig, Mvcnn, TargetKind, Task};
use crate::run::{adam, open_split, save_vars as save, selection_score};
use crate::run_dir::RunFiles;
use crate::tensor::Sample;

// The run's types, defined in [`crate::run`], under the paths the CLI and tests name them by.
pub use crate::run::{EpochRow, RunInfo, TrainConfig, ViewMode};

/// Receives progress (the CLI draws bars; tests ignore it).
pub trait Progress {
    /// Before an epoch: how many scenarios it has (before task filtering).
    fn epoch_start(&mut self, _epoch: u32, _scenarios: u64) {}
    /// After each step.
    fn step(&mut self, _scenarios_done: u64, _loss: f64) {}
    /// After an epoch's validation.
    fn epoch_end(&mut self, _row: &EpochRow, _best: bool) {}
}

/// Ignores progress.
pub struct Quiet;
impl Progress for Quiet {}

/// The first usable sample's view size (a `p_safe` run without `p_safe` fails here, at once).
fn view_size(loader: &Loader, task: Task, kind: TargetKind) -> Result<(usize, usize)> {
    for s in loader.epoch(0)? {
        let s = s?;
        if sample_target(task, kind, &s)?.is_some() && s.view_count() > 0 {
            return Ok((s.height, s.width));
        }
    }
    Err(TrainerError::config(
        "data",
        format!("the train split has no scenario the `{}` task can learn from (directional tasks need a job with skill-specific labels)", task.name()),
    ))
}

/// Trains a model; returns what `config.json` records.
pub fn train(cfg: &TrainConfig, device: &Device, progress: &mut dyn Progress) -> Result<RunInfo> {
    cfg.validate()?;
    let files = RunFiles::create(&cfg.out)?;
    let train_split = open_split(&cfg.data, "train", cfg.seed, cfg.buffer)?;
    let val_split = open_split(&cfg.data, "val", cfg.seed, cfg.buffer)?;
    let (height, width) = view_size(&train_split, cfg.task, cfg.target)?;
    let model_cfg = ModelConfig {
        variant: cfg.variant,
        task: cfg.task,
        height,
        width,
        hidden: 256,
    };
    let (vars, model) = fresh(model_cfg.clone(), device, cfg.seed)?;
    model.seed_dropout(cfg.seed);
    let mut opt = adam(&vars, cfg.lr)?;
    let mut info = RunInfo {
        train: cfg.clone(),
        model: model_cfg,
        best_epoch: 0,
        best_val: None,
        train_seconds: 0.0,
        extraction_model: (cfg.task != Task::Agnostic)
            .then(|| train_split.extraction_model().to_string()),
    };
    let mut rows: Vec<EpochRow> = Vec::new();
    let mut trained = 0f64;
    for epoch in 1..=cfg.epochs {
        let it = train_split.epoch(u64::from(epoch - 1))?;
        let epoch_total = it.remaining().max(1) as f64;
        progress.epoch_start(epoch, it.remaining());
        let start = Instant::now();
        let (mut loss_sum, mut steps, mut scenarios) = (0f64, 0u64, 0u64);
        let mut out_of_time = false;
        // Batches are read, decoded and stacked on a thread of their own, two ahead, so the
        // step never waits for the reader (it did for 12–16 % of an epoch;
        // docs/benchmarks.md "Training the MVCNN").
        std::thread::scope(|scope| -> Result<()> {
            let (tx, rx) = mpsc::sync_channel(2);
            scope.spawn(move || produce(it, cfg, device, &tx));
            for ready in rx {
                let ready = ready?;
                if !ready.last {
                    let p = match cfg.minutes {
                        Some(m) => (trained + start.elapsed().as_secs_f64()) / (m * 60.0),
                        None => {
                            (f64::from(epoch - 1) + ready.seen as f64 / epoch_total)
                                / f64::from(cfg.epochs)
                        }
                    };
                    opt.set_learning_rate(cfg.lr_at(p));
                }
                let l = step(&model, &mut opt, &ready.batch)?;
                scenarios += ready.len as u64;
                loss_sum += l;
                steps += 1;
                if ready.last {
                    break;
                }
                progress.step(ready.seen, l);
                let so_far = trained + start.elapsed().as_secs_f64();
                if cfg.minutes.is_some_and(|m| so_far >= m * 60.0) {
                    out_of_time = true;
                    break;
                }
            }
            Ok(())
        })?;
        trained += start.elapsed().as_secs_f64();
        let (val, val_loss) = validate(&model, &val_split, cfg.views, cfg.target, device)?;
        let row = EpochRow {
            epoch,
            scenarios,
            train_loss: loss_sum / steps.max(1) as f64,
            val_loss,
            val,
            elapsed_s: trained,
        };
        let best = info
            .best_val
            .as_ref()
            .is_none_or(|b| selection_score(cfg.task, &row.val) > selection_score(cfg.task, b));
        model.store_stats(&vars)?;
        if best {
            save(&vars, &files.best)?;
            info.best_epoch = epoch;
            info.best_val = Some(row.val.clone());
        }
        save(&vars, &files.last)?;
        info.train_seconds = trained;
        tracing::info!(
            epoch,
            train_loss = row.train_loss,
            val_loss,
            val_f1 = row.val.mean_f1,
            best,
            "epoch done"
        );
        progress.epoch_end(&row, best);
        rows.push(row);
        files.write_metrics(&rows, cfg.task)?;
        files.write_info(&info)?;
        if out_of_time {
            break;
        }
    }
    Ok(info)
}

/// A training batch, stacked ahead of its step.
struct ReadyBatch {
    batch: Batch,
    /// Scenarios in it.
    len: usize,
    /// Scenarios of the epoch read so far (the learning-rate schedule's clock).
    seen: u64,
    /// The epoch's last, partial batch: stepped at the learning rate of the batch before it,
    /// with no progress report.
    last: bool,
}

/// Reads an epoch, keeps what the run trains on, and sends stacked batches of `cfg.batch`
/// (and a last partial one) until the epoch ends, an error (sent on), or the receiver leaves.
fn produce(
    it: EpochIter,
    cfg: &TrainConfig,
    device: &Device,
    tx: &mpsc::SyncSender<Result<ReadyBatch>>,
) {
    let mut pending: Vec<(Sample, Vec<f32>)> = Vec::with_capacity(cfg.batch);
    let mut seen = 0u64;
    let send = |pending: &mut Vec<(Sample, Vec<f32>)>, seen: u64, last: bool| -> bool {
        let rows = match cfg.views {
            ViewMode::Multi => multi_view_rows(pending),
            ViewMode::Single => single_view_rows(pending),
        };
        let ready = stack(&rows, device).map(|batch| ReadyBatch {
            batch,
            len: pending.len(),
            seen,
            last,
        });
        drop(rows);
        pending.clear();
        let failed = ready.is_err();
        tx.send(ready).is_ok() && !failed
    };
    for s in it {
        let s = match s {
            Ok(s) => s,
            Err(e) => {
                let _ = tx.send(Err(e));
                return;
            }
        };
        seen += 1;
        if (cfg.drop_borderline && borderline(cfg.task, &s.label))
            || !cfg.keeps_scene(s.label.scene)
        {
            continue;
        }
        match sample_target(cfg.task, cfg.target, &s) {
            Ok(Some(t)) => pending.push((s, t)),
            Ok(None) => {}
            Err(e) => {
                let _ = tx.send(Err(e));
                return;
            }
        }
        if pending.len() == cfg.batch && !send(&mut pending, seen, false) {
            return;
        }
    }
    if !pending.is_empty() {
        send(&mut pending, seen, true);
    }
}

fn step(model: &Mvcnn, opt: &mut AdamW, b: &Batch) -> Result<f64> {
    let loss = model.loss(&b.views, &b.targets, true)?;
    opt.backward_step(&loss)?;
    let l = f64::from(loss.to_scalar::<f32>()?);
    if !l.is_finite() {
        return Err(TrainerError::config(
            "lr",
            format!("the training loss became {l}; try a smaller learning rate"),
        ));
    }
    Ok(l)
}

/// Validation figures and loss in the run's view mode (single-view: every view on its own):
/// the loss against the run's targets (`kind`), the figures against the nominal labels, so a
/// `p_safe` run is selected and compared on the same F1 as a nominal one.
fn validate(
    model: &Mvcnn,
    split: &Loader,
    views: ViewMode,
    kind: TargetKind,
    device: &Device,
) -> Result<(Report, f64)> {
    let task = model.config().task;
    let mut truth = Vec::new();
    let mut pred = Vec::new();
    let (mut loss_sum, mut n) = (0f64, 0usize);
    let mut chunk: Vec<(Sample, Vec<f32>)> = Vec::new();
    // The nominal labels of `chunk`'s samples, one row each.
    let mut nominal: Vec<Vec<f32>> = Vec::new();
    let mut flush =
        |chunk: &mut Vec<(Sample, Vec<f32>)>, nominal: &mut Vec<Vec<f32>>| -> Result<()> {
            if chunk.is_empty() {
                return Ok(());
            }
            let rows = match views {
                ViewMode::Multi => multi_view_rows(chunk),
                ViewMode::Single => single_view_rows(chunk),
            };
            let b = stack(&rows, device)?;
            loss_sum += f64::from(
                model
                    .loss(&b.views, &b.targets, false)?
                    .to_scalar::<f32>()?,
            ) * rows.len() as f64;
            n += rows.len();
            pred.extend(predict_rows(model, &b)?);
            // As many rows as `rows`: one per sample, or one per (sample, view).
            for ((s, _), t) in chunk.iter().zip(nominal.drain(..)) {
                let copies = match views {
                    ViewMode::Multi => 1,
                    ViewMode::Single => s.view_count(),
                };
                truth.extend(std::iter::repeat_n(t, copies));
            }
            chunk.clear();
            Ok(())
        };
    for s in split.epoch(0)? {
        let s = s?;
        let Some(t) = target(task, TargetKind::Nominal, &s.label)? else {
            continue;
        };
        let learned = match kind {
            TargetKind::Nominal => t.clone(),
            TargetKind::PSafe => sample_target(task, kind, &s)?.unwrap_or_else(|| t.clone()),
        };
        chunk.push((s, learned));
        nominal.push(t);
        if chunk.len() == 64 {
            flush(&mut chunk, &mut nominal)?;
        }
    }
    flush(&mut chunk, &mut nominal)?;
    Ok((report(&truth, &pred), loss_sum / n.max(1) as f64))
}
