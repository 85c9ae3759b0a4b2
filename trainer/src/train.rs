//! Training runs: stream the train split through the [`Loader`], step Adam, evaluate on the
//! validation split after every epoch, keep the best model (thesis §4.2: best weighted F1 for
//! the agnostic task, lowest Hamming loss for directions, lowest MSE for continuous labels),
//! and leave a run directory a user can read: `config.json`, `metrics.csv`, `curves.png`,
//! `model.safetensors` (best) and `last.safetensors`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use candle_core::Device;
use candle_nn::{AdamW, Optimizer, ParamsAdamW, VarMap};
use farm_dataset::Location;
use serde::{Deserialize, Serialize};

use crate::batch::{borderline, multi_view_rows, single_view_rows, stack, target};
use crate::error::{Result, TrainerError};
use crate::eval::predict_rows;
use crate::loader::{Loader, LoaderConfig};
use crate::metrics::{report, Report};
use crate::model::{fresh, ModelConfig, Mvcnn, Task, Variant};
use crate::run_dir::{write_atomically, RunFiles};
use crate::tensor::Sample;

/// How views reach the network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ViewMode {
    /// MVCNN: every view of a scenario at once, max-pooled.
    Multi,
    /// One view at a time (the thesis' single-view models, trained on every view).
    Single,
}

/// A training run's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// Dataset root (holds `manifest.json`): a directory or an `s3://` / `gs://` prefix.
    pub data: Location,
    /// Run directory (created).
    pub out: PathBuf,
    /// What to learn.
    pub task: Task,
    /// Network size.
    pub variant: Variant,
    /// Multi- or single-view.
    pub views: ViewMode,
    /// Most epochs (80 in the thesis).
    pub epochs: u32,
    /// Stop after this much training time (minutes), evaluating the partial epoch.
    pub minutes: Option<f64>,
    /// Scenarios per step (32 in the thesis).
    pub batch: usize,
    /// Adam learning rate (1e-4 in the thesis).
    pub lr: f64,
    /// Seed of the weights and of the shuffle.
    pub seed: u64,
    /// Shuffle window (scenarios).
    pub buffer: u64,
    /// Fraction of the run (of `minutes` when set, else of `epochs`) at the end over which the
    /// learning rate falls linearly to 2 % of `lr`; 0 keeps it constant, as the thesis did.
    #[serde(default)]
    pub decay: f64,
    /// Leave out of training the scenarios whose labels for the task are borderline
    /// ([`crate::batch::borderline`]); validation and evaluation still score every scenario,
    /// so runs with and without it compare on the same splits.
    #[serde(default)]
    pub drop_borderline: bool,
}

impl TrainConfig {
    /// Thesis defaults (§4.2.1) for a dataset and run directory.
    pub fn new(data: Location, out: PathBuf, task: Task) -> Self {
        TrainConfig {
            data,
            out,
            task,
            variant: Variant::Small,
            views: ViewMode::Multi,
            epochs: 80,
            minutes: None,
            batch: 32,
            lr: 1e-4,
            seed: 0,
            buffer: 2048,
            decay: 0.0,
            drop_borderline: false,
        }
    }

    /// The learning rate at progress `p` ∈ [0, 1] of the run: constant, then (with `decay`) a
    /// linear fall over the last `decay` of it. Why: at a rate high enough to learn fast in a
    /// short budget the validation figure is noisy from step to step; annealing at the end
    /// settles it (the warmup-stable-decay recipe, without the warm-up Adam does not need here).
    pub fn lr_at(&self, p: f64) -> f64 {
        if self.decay <= 0.0 || p < 1.0 - self.decay {
            return self.lr;
        }
        let left = ((1.0 - p) / self.decay).clamp(0.0, 1.0);
        self.lr * (0.02 + 0.98 * left)
    }

    fn validate(&self) -> Result<()> {
        if self.batch == 0 || self.batch > 4096 {
            return Err(TrainerError::config("batch", "expected 1..=4096 scenarios"));
        }
        if !(self.lr.is_finite() && self.lr > 0.0 && self.lr < 1.0) {
            return Err(TrainerError::config(
                "lr",
                "expected a learning rate in (0, 1)",
            ));
        }
        if !(self.decay.is_finite() && (0.0..=1.0).contains(&self.decay)) {
            return Err(TrainerError::config(
                "decay",
                "expected a fraction in [0, 1]",
            ));
        }
        if self.epochs == 0 {
            return Err(TrainerError::config("epochs", "expected at least 1"));
        }
        if let Some(m) = self.minutes {
            if !(m.is_finite() && m > 0.0) {
                return Err(TrainerError::config(
                    "minutes",
                    "expected a positive number",
                ));
            }
        }
        Ok(())
    }
}

/// What a run writes beside its weights (`config.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunInfo {
    /// How it was trained.
    pub train: TrainConfig,
    /// How to rebuild the network.
    pub model: ModelConfig,
    /// Epoch of `model.safetensors`.
    pub best_epoch: u32,
    /// Its validation figures.
    pub best_val: Option<Report>,
    /// Training time (s), evaluation excluded.
    pub train_seconds: f64,
    /// For a directional task, the extraction model of the labels it learned (the dataset
    /// manifest's): a model is only comparable with runs on the same model's labels.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub extraction_model: Option<String>,
}

/// One row of `metrics.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochRow {
    /// 1-based epoch.
    pub epoch: u32,
    /// Scenarios trained on this epoch (fewer when the time limit cut it).
    pub scenarios: u64,
    /// Mean training loss.
    pub train_loss: f64,
    /// Mean validation loss.
    pub val_loss: f64,
    /// Validation figures.
    pub val: Report,
    /// Training time so far (s).
    pub elapsed_s: f64,
}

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

/// Better-is-which for the task's model selection figure.
pub fn selection_score(task: Task, r: &Report) -> f64 {
    match task {
        Task::Agnostic => r.mean_f1,
        Task::Directions => -r.hamming,
        Task::DirectionsContinuous => -r.mse,
    }
}

/// Opens a split for reading in a run.
pub fn open_split(data: &Location, split: &str, seed: u64, buffer: u64) -> Result<Loader> {
    Loader::open_at(
        data,
        LoaderConfig {
            split: split.into(),
            seed,
            buffer,
            threads: 1,
            ..LoaderConfig::default()
        },
    )
}

/// The first usable sample's view size.
fn view_size(loader: &Loader, task: Task) -> Result<(usize, usize)> {
    for s in loader.epoch(0)? {
        let s = s?;
        if target(task, &s.label).is_some() {
            if let Some(v) = s.views.first() {
                return Ok((v.height, v.width));
            }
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
    let (height, width) = view_size(&train_split, cfg.task)?;
    let model_cfg = ModelConfig {
        variant: cfg.variant,
        task: cfg.task,
        height,
        width,
        hidden: 256,
    };
    let (vars, model) = fresh(model_cfg.clone(), device, cfg.seed)?;
    model.seed_dropout(cfg.seed);
    let mut opt = AdamW::new(
        vars.all_vars(),
        ParamsAdamW {
            lr: cfg.lr,
            // Adam as in the thesis: no decoupled weight decay.
            weight_decay: 0.0,
            ..ParamsAdamW::default()
        },
    )?;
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
        let mut pending: Vec<(Sample, Vec<f32>)> = Vec::with_capacity(cfg.batch);
        let mut seen = 0u64;
        let mut out_of_time = false;
        for s in it {
            let s = s?;
            seen += 1;
            if cfg.drop_borderline && borderline(cfg.task, &s.label) {
                continue;
            }
            if let Some(t) = target(cfg.task, &s.label) {
                pending.push((s, t));
            }
            if pending.len() == cfg.batch {
                let p = match cfg.minutes {
                    Some(m) => (trained + start.elapsed().as_secs_f64()) / (m * 60.0),
                    None => {
                        (f64::from(epoch - 1) + seen as f64 / epoch_total) / f64::from(cfg.epochs)
                    }
                };
                opt.set_learning_rate(cfg.lr_at(p));
                let l = step(&model, &mut opt, &pending, cfg.views, device)?;
                scenarios += pending.len() as u64;
                pending.clear();
                loss_sum += l;
                steps += 1;
                progress.step(seen, l);
                let so_far = trained + start.elapsed().as_secs_f64();
                if cfg.minutes.is_some_and(|m| so_far >= m * 60.0) {
                    out_of_time = true;
                    break;
                }
            }
        }
        if !pending.is_empty() && !out_of_time {
            loss_sum += step(&model, &mut opt, &pending, cfg.views, device)?;
            scenarios += pending.len() as u64;
            steps += 1;
        }
        trained += start.elapsed().as_secs_f64();
        let (val, val_loss) = validate(&model, &val_split, cfg.views, device)?;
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

fn step(
    model: &Mvcnn,
    opt: &mut AdamW,
    samples: &[(Sample, Vec<f32>)],
    views: ViewMode,
    device: &Device,
) -> Result<f64> {
    let rows = match views {
        ViewMode::Multi => multi_view_rows(samples),
        ViewMode::Single => single_view_rows(samples),
    };
    let b = stack(&rows, device)?;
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

/// Validation figures and loss in the run's view mode (single-view: every view on its own).
fn validate(
    model: &Mvcnn,
    split: &Loader,
    views: ViewMode,
    device: &Device,
) -> Result<(Report, f64)> {
    let mut truth = Vec::new();
    let mut pred = Vec::new();
    let (mut loss_sum, mut n) = (0f64, 0usize);
    let mut chunk: Vec<(Sample, Vec<f32>)> = Vec::new();
    let mut flush = |chunk: &mut Vec<(Sample, Vec<f32>)>| -> Result<()> {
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
        truth.extend(b.truth);
        chunk.clear();
        Ok(())
    };
    for s in split.epoch(0)? {
        let s = s?;
        if let Some(t) = target(model.config().task, &s.label) {
            chunk.push((s, t));
        }
        if chunk.len() == 64 {
            flush(&mut chunk)?;
        }
    }
    flush(&mut chunk)?;
    Ok((report(&truth, &pred), loss_sum / n.max(1) as f64))
}

fn save(vars: &VarMap, path: &Path) -> Result<()> {
    write_atomically(path, |tmp| Ok(vars.save(tmp)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_learning_rate_holds_then_falls_linearly_to_two_percent() {
        let mut c = TrainConfig::new(Location::Local("d".into()), "o".into(), Task::Agnostic);
        c.lr = 1e-3;
        assert_eq!(c.lr_at(0.0), 1e-3);
        assert_eq!(c.lr_at(1.0), 1e-3, "no decay by default (the thesis)");
        c.decay = 0.25;
        assert_eq!(c.lr_at(0.75), 1e-3);
        assert!((c.lr_at(0.875) - 1e-3 * (0.02 + 0.98 * 0.5)).abs() < 1e-12);
        assert!((c.lr_at(1.0) - 2e-5).abs() < 1e-12);
        assert!(
            (c.lr_at(1.5) - 2e-5).abs() < 1e-12,
            "past the budget it stays at the floor"
        );
        c.decay = 1.5;
        assert!(
            matches!(c.validate(), Err(TrainerError::Config { field, .. }) if field == "decay")
        );
    }
}
