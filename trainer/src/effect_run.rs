//! Runs of the effect-mask head ([`crate::effect`]): `farm train --task effect-mask` (stream
//! the train split, step Adam on every view, score the validation split after each epoch, keep
//! the epoch and cut best by IoU per data point over the unstable scenarios) and `farm eval` on such a run, beside the empty-mask and
//! above-the-target baselines. The run directory is laid out as the MVCNN's
//! ([`crate::run_dir::RunFiles`]); its `config.json` says `"kind": "effect-mask"`.

use std::path::{Path, PathBuf};

use candle_core::{DType, Device, Tensor};
use candle_nn::{AdamW, Optimizer, VarBuilder, VarMap};
use serde::{Deserialize, Serialize};

use crate::batch::borderline;
use crate::effect::{
    above_masks, fresh, view_batch, EffectNet, PixelCounts, PointScores, PointSums, THRESHOLDS,
};
use crate::error::{Result, TrainerError};
use crate::fit;
use crate::loader::Loader;
use crate::model::Task;
use crate::run::{adam, open_split, Head, TrainConfig};
use crate::run_dir::RunFiles;
use crate::tensor::Sample;
use farm_dataset::Location;
use farm_report::plot::{plot_curves, Series};

/// What `config.json` of an effect-mask run says it is.
pub const KIND: &str = "effect-mask";

/// Pixel figures of one method on one split.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct EffectScores {
    /// Pixel precision.
    pub precision: f64,
    /// Pixel recall.
    pub recall: f64,
    /// Intersection over union of all predicted and true pixels.
    pub iou: f64,
    /// The counts behind them.
    pub pixels: PixelCounts,
    /// The threshold a predicted mask was cut at (0.5 for the baselines' 0/1 masks).
    #[serde(default = "half")]
    pub threshold: f32,
    /// On a head's validation cuts: the IoU per data point over the unstable scenarios alone,
    /// the figure Table 5.6 leads with (docs/evaluation.md "Table 5.6's conventions"), so the
    /// epoch and the cut are chosen on what is reported; `None` elsewhere, or with no
    /// unstable scenario to score.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub unstable_point_iou: Option<f64>,
}

fn half() -> f32 {
    0.5
}

impl From<PixelCounts> for EffectScores {
    fn from(c: PixelCounts) -> Self {
        EffectScores::at(c, 0.5)
    }
}

impl EffectScores {
    fn at(c: PixelCounts, threshold: f32) -> Self {
        EffectScores {
            precision: c.precision(),
            recall: c.recall(),
            iou: c.iou(),
            pixels: c,
            threshold,
            unstable_point_iou: None,
        }
    }

    /// What a head's epoch and cut are chosen on: the per-data-point IoU over the unstable
    /// scenarios, or the pooled IoU where there is none.
    pub fn selection(&self) -> f64 {
        self.unstable_point_iou.unwrap_or(self.iou)
    }
}

/// One epoch of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EffectEpoch {
    /// 1-based.
    pub epoch: u32,
    /// Mean training loss.
    pub train_loss: f64,
    /// Validation figures.
    pub val: EffectScores,
    /// Seconds of training so far.
    pub elapsed_s: f64,
}

/// What `config.json` records.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EffectRunInfo {
    /// Always [`KIND`].
    pub kind: String,
    /// The settings (runs from before the one config read back through [`stored_settings`]).
    #[serde(deserialize_with = "stored_settings")]
    pub train: TrainConfig,
    /// View height (px).
    pub height: usize,
    /// View width (px).
    pub width: usize,
    /// Epoch of the kept model.
    pub best_epoch: u32,
    /// Its validation figures.
    pub best_val: Option<EffectScores>,
    /// Seconds of training.
    pub train_seconds: f64,
    /// Whether `best_val.threshold` was chosen on the validation split (runs from before
    /// that read false: their figures are at 0.5).
    #[serde(default)]
    pub threshold_chosen: bool,
}

/// Reads a run's settings. Runs from before the one config stored only the effect head's own
/// fields (data, out, epochs, minutes, batch, lr, seed; decay from later) and trained with the
/// thesis' defaults for the rest, which [`TrainConfig::effect_mask`] holds: a missing key takes
/// its value from there, so the legacy form needs no field list of its own.
fn stored_settings<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> std::result::Result<TrainConfig, D::Error> {
    use serde::de::Error;
    let mut stored = serde_json::Value::deserialize(d)?;
    let defaults = serde_json::to_value(TrainConfig::effect_mask(
        Location::Local(PathBuf::new()),
        PathBuf::new(),
    ))
    .map_err(D::Error::custom)?;
    if let (Some(s), Some(defaults)) = (stored.as_object_mut(), defaults.as_object()) {
        for (key, value) in defaults {
            s.entry(key.as_str()).or_insert_with(|| value.clone());
        }
    }
    TrainConfig::deserialize(stored).map_err(D::Error::custom)
}

/// Trains the head; `on_epoch` sees each epoch's row (the CLI prints it).
pub fn train_effect(
    cfg: &TrainConfig,
    device: &Device,
    on_epoch: &mut dyn FnMut(&EffectEpoch, bool),
) -> Result<EffectRunInfo> {
    cfg.validate()?;
    if cfg.head != Head::EffectMask {
        return Err(TrainerError::config(
            "head",
            "an MVCNN run trains through farm_trainer::train::train",
        ));
    }
    let files = RunFiles::create(&cfg.out)?;
    let train_split = cfg.open("train")?;
    let val_split = cfg.open("val")?;
    let mut ahead = fit::Ahead::new(&train_split)?;
    let (height, width) = first_view_size(&train_split)?;
    let (vars, net) = fresh(height, width, device, cfg.seed)?;
    let mut opt = adam(&vars, cfg.lr)?;
    let mut info = EffectRunInfo {
        kind: KIND.into(),
        train: cfg.clone(),
        height,
        width,
        best_epoch: 0,
        best_val: None,
        train_seconds: 0.0,
        threshold_chosen: true,
    };
    let mut rows: Vec<EffectEpoch> = Vec::new();
    let schedule = cfg.schedule();
    let batcher = ViewsBatcher { cfg, device };
    let mut chooser = fit::Best::default();
    for epoch in 1..=cfg.epochs {
        let t = fit::epoch(
            &batcher,
            &mut ahead,
            epoch,
            cfg.batch,
            &schedule,
            info.train_seconds,
            &mut opt,
            &mut |(x, m), opt| step(&net, opt, x, m),
            &mut |_| {},
        )?;
        info.train_seconds += t.seconds;
        net.store_stats(&vars)?;
        let val = best_cut(&val_split, &net, device)?;
        let row = EffectEpoch {
            epoch,
            train_loss: t.loss_sum / t.steps.max(1) as f64,
            val,
            elapsed_s: info.train_seconds,
        };
        let best = chooser.offer(val.selection());
        files.keep(&vars, best)?;
        if best {
            info.best_epoch = epoch;
            info.best_val = Some(val);
        }
        on_epoch(&row, best);
        rows.push(row);
        write_metrics(&files, &rows)?;
        write_info(&files.info, &info)?;
        if t.out_of_time {
            break;
        }
    }
    Ok(info)
}

fn first_view_size(loader: &Loader) -> Result<(usize, usize)> {
    if let Some(s) = loader.first_where(|s| Ok(s.view_count() > 0))? {
        return Ok((s.height, s.width));
    }
    Err(TrainerError::config(
        "data",
        "the train split has no scenario with views",
    ))
}

/// What the effect head trains on: every scenario the run keeps (borderline deletions dropped
/// on request, the scene fraction), each view a row with its effect mask.
struct ViewsBatcher<'a> {
    cfg: &'a TrainConfig,
    device: &'a Device,
}

impl fit::Batcher for ViewsBatcher<'_> {
    type Kept = Sample;
    type Batch = (Tensor, Tensor);

    fn keep(&self, s: Sample) -> Result<Option<Sample>> {
        let cfg = self.cfg;
        let dropped = cfg.drop_borderline && borderline(Task::Agnostic, &s.label);
        Ok((!dropped && cfg.keeps_scene(s.label.scene)).then_some(s))
    }

    fn stack(&self, kept: &[Sample]) -> Result<(Tensor, Tensor)> {
        let refs: Vec<&Sample> = kept.iter().collect();
        view_batch(&refs, self.device)
    }
}

fn step(net: &EffectNet, opt: &mut AdamW, x: &Tensor, m: &Tensor) -> Result<f64> {
    let loss = net.loss(x, m, true)?;
    opt.backward_step(&loss)?;
    Ok(f64::from(loss.to_scalar::<f32>()?))
}

fn predict(net: &EffectNet, s: &Sample, device: &Device) -> Result<Vec<f32>> {
    let (x, _) = view_batch(&[s], device)?;
    let p = candle_nn::ops::sigmoid(&net.forward(&x, false)?)?;
    Ok(p.flatten_all()?.to_vec1::<f32>()?)
}

/// The head's figures on every sample of a split at each of [`THRESHOLDS`], in one pass, each
/// with its per-data-point IoU over the split's unstable scenarios.
fn cuts(split: &Loader, net: &EffectNet, device: &Device) -> Result<Vec<EffectScores>> {
    let mut counts = [PixelCounts::default(); THRESHOLDS.len()];
    let mut points = [PointSums::default(); THRESHOLDS.len()];
    for s in split.epoch(0)? {
        let s = s?;
        let p = predict(net, &s, device)?;
        let moves = !s.label.agnostic.stable;
        for ((c, u), &t) in counts.iter_mut().zip(points.iter_mut()).zip(&THRESHOLDS) {
            c.add_at(&p, &s.effect, t);
            if moves {
                u.add_at(&p, &s.effect, t);
            }
        }
    }
    Ok(counts
        .iter()
        .zip(&points)
        .zip(THRESHOLDS)
        .map(|((&c, u), t)| {
            let mut e = EffectScores::at(c, t);
            let u = u.scores();
            e.unstable_point_iou = (u.points > 0).then_some(u.iou);
            e
        })
        .collect())
}

/// The threshold that scores best on `split` (the validation split) by
/// [`EffectScores::selection`], and its figures.
fn best_cut(split: &Loader, net: &EffectNet, device: &Device) -> Result<EffectScores> {
    let all = cuts(split, net, device)?;
    let mut best = all[0];
    for s in &all[1..] {
        if s.selection() > best.selection() {
            best = *s;
        }
    }
    Ok(best)
}

fn write_info(path: &Path, info: &EffectRunInfo) -> Result<()> {
    let text = serde_json::to_vec_pretty(info)
        .map_err(|e| TrainerError::config("config.json", e.to_string()))?;
    farm_dataset::atomic::write_via(path, |tmp| std::fs::write(tmp, &text))
        .map_err(|e| TrainerError::io(path, e))
}

fn write_metrics(files: &RunFiles, rows: &[EffectEpoch]) -> Result<()> {
    let mut csv =
        String::from("epoch,train_loss,val_threshold,val_precision,val_recall,val_iou,elapsed_s\n");
    for r in rows {
        csv.push_str(&format!(
            "{},{:.6},{},{:.4},{:.4},{:.4},{:.1}\n",
            r.epoch,
            r.train_loss,
            r.val.threshold,
            r.val.precision,
            r.val.recall,
            r.val.iou,
            r.elapsed_s
        ));
    }
    farm_dataset::atomic::write_via(&files.csv, |tmp| std::fs::write(tmp, &csv))
        .map_err(|e| TrainerError::io(&files.csv, e))?;
    let points = |f: fn(&EffectEpoch) -> f64| -> Vec<(f64, f64)> {
        rows.iter().map(|r| (f64::from(r.epoch), f(r))).collect()
    };
    let loss = [Series::new(
        "train loss",
        [200, 60, 40],
        points(|r| r.train_loss),
    )];
    let val = [
        Series::new("val IoU", [40, 110, 200], points(|r| r.val.iou)),
        Series::new("val precision", [60, 160, 60], points(|r| r.val.precision)),
        Series::new("val recall", [160, 90, 170], points(|r| r.val.recall)),
    ];
    let png = plot_curves(&[("loss", &loss[..]), ("validation", &val[..])])
        .map_err(|e| TrainerError::io(&files.plot, e))?;
    farm_dataset::atomic::write_via(&files.plot, |tmp| std::fs::write(tmp, &png))
        .map_err(|e| TrainerError::io(&files.plot, e))
}

/// Whether `run` is an effect-mask run (its `config.json` says so).
pub fn is_effect_run(run: &Path) -> bool {
    std::fs::read(RunFiles::at(run).info)
        .ok()
        .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
        .is_some_and(|v| v.get("kind").and_then(|k| k.as_str()) == Some(KIND))
}

/// The threshold a run's masks are cut at: its best epoch's, or, for a run from before
/// thresholds were chosen (its figures at 0.5), the best on `data`'s validation split now.
pub fn run_threshold(
    net: &EffectNet,
    info: &EffectRunInfo,
    data: &Location,
    device: &Device,
) -> Result<f32> {
    match info.best_val {
        Some(v) if v.threshold != 0.5 || info.threshold_chosen => Ok(v.threshold),
        _ => Ok(best_cut(&open_split(data, "val", 0, 64)?, net, device)?.threshold),
    }
}

/// Loads an effect-mask run's best model.
pub fn load_effect(run: &Path, device: &Device) -> Result<(EffectNet, EffectRunInfo)> {
    let files = RunFiles::at(run);
    let bytes = std::fs::read(&files.info).map_err(|e| TrainerError::io(&files.info, e))?;
    let info: EffectRunInfo = serde_json::from_slice(&bytes).map_err(|e| {
        TrainerError::config(
            "run",
            format!("{}: not an effect-mask run: {e}", files.info.display()),
        )
    })?;
    let mut vars = VarMap::new();
    let net = EffectNet::new(
        info.height,
        info.width,
        VarBuilder::from_varmap(&vars, DType::F32, device),
    )?;
    vars.load(&files.best)
        .map_err(|e| TrainerError::config("run", format!("{}: {e}", files.best.display())))?;
    Ok((net, info))
}

/// An effect-mask table: the model (when there is one) and the two baselines on a split.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EffectEvaluation {
    /// Split scored.
    pub split: String,
    /// Scenarios scored.
    pub scenarios: u64,
    /// The head's figures (none when only the baselines were asked for).
    pub model: Option<EffectScores>,
    /// The head at every cut of [`crate::effect::THRESHOLDS`]: its precision / recall trade-off,
    /// so it can be read at another operating point (the thesis kept its most precise model).
    #[serde(default)]
    pub model_by_cut: Vec<EffectScores>,
    /// The empty mask.
    pub empty: EffectScores,
    /// Every block whose centre is above the target's top face.
    pub above: EffectScores,
    /// Scenarios whose deletion is unstable (the only ones with effect pixels to find).
    #[serde(default)]
    pub unstable_scenarios: u64,
    /// The head on the unstable scenarios alone, at its cut: the figures without the stable
    /// scenarios' views, where every marked pixel is a false positive.
    #[serde(default)]
    pub model_unstable: Option<EffectScores>,
    /// The above-the-target rule on the unstable scenarios alone.
    #[serde(default)]
    pub above_unstable: EffectScores,
    /// Per data point (the thesis' Table 5.6): the head at its cut.
    #[serde(default)]
    pub model_points: Option<PointScores>,
    /// Per data point: the empty mask.
    #[serde(default)]
    pub empty_points: PointScores,
    /// Per data point: every block above the target.
    #[serde(default)]
    pub above_points: PointScores,
    /// The above-the-target rule gated by a deletion model: an empty mask where the model calls
    /// the deletion stable, the blocks above the target where it calls it unstable (when the
    /// caller gave a gate).
    #[serde(default)]
    pub gated: Option<EffectScores>,
    /// The gated rule per data point.
    #[serde(default)]
    pub gated_points: Option<PointScores>,
    /// Each data point's IoU per method, for intervals that resample scenes (not stored).
    #[serde(skip)]
    pub per_point: PerPoint,
}

/// Each scored scenario's IoU per method, in scoring order; a method not scored has none.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PerPoint {
    /// (scene id, target) of each scenario.
    pub key: Vec<(u64, u32)>,
    /// The head at its cut.
    pub model: Vec<f32>,
    /// The empty mask.
    pub empty: Vec<f32>,
    /// Every block above the target.
    pub above: Vec<f32>,
    /// The gated rule.
    pub gated: Vec<f32>,
}

/// A deletion model's call on a scenario: true when it predicts something moves.
pub type Gate<'a> = &'a dyn Fn(&Sample) -> Result<bool>;

/// Which scenarios of a split are scored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scope {
    /// Every scenario: a stable one, correctly left empty, scores 1 per data point.
    All,
    /// The unstable deletions only, the ones with something to find: the convention under
    /// which an empty mask scores about 0, as the thesis' Table 5.6 figures require (its
    /// Clutter head's 0.36 is below what an empty mask scores on every scenario of a 63 %
    /// stable set, docs/evaluation.md "Table 5.6's conventions").
    Unstable,
}

/// Scores the head (if any) and both baselines on `split` (its scenarios in `scope`) in one
/// pass; under [`Scope::Unstable`] a split without an unstable deletion scores none
/// (`scenarios` 0).
pub fn evaluate_effect(
    net: Option<(&EffectNet, f32)>,
    gate: Option<Gate<'_>>,
    data: &Location,
    split: &str,
    scope: Scope,
    device: &Device,
) -> Result<EffectEvaluation> {
    let (mut model_p, mut empty_p, mut above_p, mut gated_p) = (
        PointSums::default(),
        PointSums::default(),
        PointSums::default(),
        PointSums::default(),
    );
    let mut gated = PixelCounts::default();
    let loader = open_split(data, split, 0, 64)?;
    let (mut model, mut empty, mut above) = (
        PixelCounts::default(),
        PixelCounts::default(),
        PixelCounts::default(),
    );
    let mut by_cut = [PixelCounts::default(); crate::effect::THRESHOLDS.len()];
    let (mut model_u, mut above_u) = (PixelCounts::default(), PixelCounts::default());
    let (mut scenarios, mut unstable) = (0u64, 0u64);
    let mut per_point = PerPoint::default();
    for s in loader.epoch(0)? {
        let s = s?;
        let moves = !s.label.agnostic.stable;
        if scope == Scope::Unstable && !moves {
            continue;
        }
        scenarios += 1;
        per_point.key.push((s.label.scene.0, s.label.target));
        unstable += u64::from(moves);
        if let Some((net, threshold)) = net {
            let p = predict(net, &s, device)?;
            model.add_at(&p, &s.effect, threshold);
            if moves {
                model_u.add_at(&p, &s.effect, threshold);
            }
            for (c, &t) in by_cut.iter_mut().zip(&crate::effect::THRESHOLDS) {
                c.add_at(&p, &s.effect, t);
            }
            per_point
                .model
                .push(model_p.add_at(&p, &s.effect, threshold) as f32);
        }
        let none = vec![0.0; s.effect.len()];
        empty.add(&none, &s.effect);
        per_point
            .empty
            .push(empty_p.add_at(&none, &s.effect, 0.5) as f32);
        let a = above_masks(&s);
        above.add(&a, &s.effect);
        per_point
            .above
            .push(above_p.add_at(&a, &s.effect, 0.5) as f32);
        if let Some(g) = gate {
            let m = if g(&s)? { &a } else { &none };
            gated.add(m, &s.effect);
            per_point
                .gated
                .push(gated_p.add_at(m, &s.effect, 0.5) as f32);
        }
        if moves {
            above_u.add(&a, &s.effect);
        }
    }
    // A split may hold no unstable deletion (`scenarios` says so); it must hold scenarios.
    if scenarios == 0 && scope == Scope::All {
        return Err(TrainerError::config(
            "split",
            format!("the `{split}` split has no scenarios to score"),
        ));
    }
    Ok(EffectEvaluation {
        split: split.into(),
        scenarios,
        model: net.map(|(_, t)| EffectScores::at(model, t)),
        model_by_cut: match net {
            Some(_) => by_cut
                .iter()
                .zip(&crate::effect::THRESHOLDS)
                .map(|(&c, &t)| EffectScores::at(c, t))
                .collect(),
            None => Vec::new(),
        },
        empty: empty.into(),
        above: above.into(),
        unstable_scenarios: unstable,
        model_unstable: net.map(|(_, t)| EffectScores::at(model_u, t)),
        above_unstable: above_u.into(),
        model_points: net.map(|_| model_p.scores()),
        empty_points: empty_p.scores(),
        above_points: above_p.scores(),
        gated: gate.map(|_| gated.into()),
        gated_points: gate.map(|_| gated_p.scores()),
        per_point,
    })
}

#[cfg(test)]
mod tests;
