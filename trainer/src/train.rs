//! Training runs: stream the train split through the [`Loader`], step Adam, evaluate on the
//! validation split after every epoch, keep the best model (thesis §4.2: best weighted F1 for
//! the agnostic task, lowest Hamming loss for directions, lowest MSE for continuous labels),
//! and leave a run directory a user can read: `config.json`, `metrics.csv`, `curves.png`,
//! `model.safetensors` (best) and `last.safetensors`.
//!
//! Owns the run's epochs and [`Progress`] (an epoch itself is [`crate::fit`]'s); what a run is (settings, `config.json`, rows of
//! `metrics.csv`, model selection, opening a split) is [`crate::run`]'s, its files
//! [`crate::run_dir`]'s.

use candle_core::Device;
use candle_nn::{AdamW, Optimizer};

use crate::batch::{
    borderline, multi_view_rows, predict_rows, sample_target, single_view_rows, stack, target,
    Batch,
};
use crate::error::{Result, TrainerError};
use crate::fit;
use crate::loader::Loader;
use crate::metrics::{report, Report};
use crate::model::{fresh, ModelConfig, Mvcnn, TargetKind, Task};
use crate::run::{adam, selection_score};
use crate::run_dir::RunFiles;
use crate::tensor::Sample;

// The run's types, defined in [`crate::run`], under the paths the CLI and tests name them by.
pub use crate::run::{EpochRow, Head, RunInfo, TrainConfig, ViewMode};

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
    let first = loader
        .first_where(|s| Ok(sample_target(task, kind, s)?.is_some() && s.view_count() > 0))?;
    if let Some(s) = first {
        return Ok((s.height, s.width));
    }
    Err(TrainerError::config(
        "data",
        format!("the train split has no scenario the `{}` task can learn from (directional tasks need a job with skill-specific labels)", task.name()),
    ))
}

/// Trains a model; returns what `config.json` records.
pub fn train(cfg: &TrainConfig, device: &Device, progress: &mut dyn Progress) -> Result<RunInfo> {
    cfg.validate()?;
    if cfg.head != Head::Mvcnn {
        return Err(TrainerError::config(
            "head",
            "an effect-mask run trains through farm_trainer::effect_run::train_effect",
        ));
    }
    let files = RunFiles::create(&cfg.out)?;
    let train_split = cfg.open("train")?;
    let val_split = cfg.open("val")?;
    let mut ahead = fit::Ahead::new(&train_split)?;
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
    let batcher = ClassBatcher { cfg, device };
    let schedule = cfg.schedule();
    let mut chooser = fit::Best::default();
    for epoch in 1..=cfg.epochs {
        let t = fit::epoch(
            &batcher,
            &mut ahead,
            epoch,
            cfg.batch,
            &schedule,
            trained,
            &mut opt,
            &mut |b, opt| step(&model, opt, b),
            &mut |e| match e {
                fit::Event::Start { scenarios } => progress.epoch_start(epoch, scenarios),
                fit::Event::Step { seen, loss } => progress.step(seen, loss),
            },
        )?;
        trained += t.seconds;
        let (val, val_loss) = validate(&model, &val_split, cfg, device)?;
        let row = EpochRow {
            epoch,
            scenarios: t.scenarios,
            train_loss: t.loss_sum / t.steps.max(1) as f64,
            val_loss,
            val,
            elapsed_s: trained,
        };
        let best = chooser.offer(selection_score(cfg.task, &row.val));
        model.store_stats(&vars)?;
        files.keep(&vars, best)?;
        if best {
            info.best_epoch = epoch;
            info.best_val = Some(row.val.clone());
        }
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
        if t.out_of_time {
            break;
        }
    }
    Ok(info)
}

/// What a classification or continuous head trains on: scenarios the run keeps (borderline
/// ones dropped on request, the scene fraction) with a target for its task, stacked per view
/// mode.
struct ClassBatcher<'a> {
    cfg: &'a TrainConfig,
    device: &'a Device,
}

impl fit::Batcher for ClassBatcher<'_> {
    type Kept = (Sample, Vec<f32>);
    type Batch = Batch;

    fn keep(&self, s: Sample) -> Result<Option<Self::Kept>> {
        let cfg = self.cfg;
        if (cfg.drop_borderline && borderline(cfg.task, &s.label))
            || !cfg.keeps_scene(s.label.scene)
            || !cfg.keeps_size(s.label.key.param)
        {
            return Ok(None);
        }
        Ok(sample_target(cfg.task, cfg.target, &s)?.map(|t| (s, t)))
    }

    fn stack(&self, kept: &[Self::Kept]) -> Result<Batch> {
        let rows = match self.cfg.views {
            ViewMode::Multi => multi_view_rows(kept),
            ViewMode::Single => single_view_rows(kept),
        };
        stack(&rows, self.device)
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
    cfg: &TrainConfig,
    device: &Device,
) -> Result<(Report, f64)> {
    let (views, kind) = (cfg.views, cfg.target);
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
        // A size the run leaves out is not validated on either: its epoch is chosen blind.
        if !cfg.keeps_size(s.label.key.param) {
            continue;
        }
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
