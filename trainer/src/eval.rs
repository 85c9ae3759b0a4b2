//! Evaluation as thesis §5.2–5.3 reports it, on one split: the multi-view network (MVCNN),
//! each single view through the same network, the post-training mean of the single-view
//! predictions (§3.1.2), and the Random Assignment and Pick Any baselines on the same labels;
//! for the binary tasks also the network's calibration (ECE, and against `p_safe` when the
//! split's labels carry it, ECE and Brier score), whatever target it was trained towards.
//! Owns loading a run's best model ([`load`]) and [`Evaluation`]; uses [`crate::run`] and
//! [`crate::run_dir`], never [`crate::train`].

use std::path::Path;

use farm_dataset::Location;

use candle_core::{DType, Device};
use candle_nn::{VarBuilder, VarMap};
use serde::{Deserialize, Serialize};

use crate::batch::{multi_view_rows, single_view_rows, stack, target};
use crate::error::{Result, TrainerError};
use crate::geometry::{deletable, direction_safe, SupportGraph};
use crate::metrics::{calibration, pick_any, random_assignment, report, Calibration, Report};
use crate::model::{Mvcnn, TargetKind, Task};
use crate::run::{open_split, selection_score, RunInfo, ViewMode};
use crate::run_dir::{read_info, BEST};
use crate::tensor::Sample;

// Defined in [`crate::batch`] (training's validation predicts the same way); kept at its old path.
pub use crate::batch::predict_rows;

/// Labels or predictions, one row per scenario.
type Rows = Vec<Vec<f32>>;

/// Loads a run's best model.
pub fn load(run: &Path, device: &Device) -> Result<(Mvcnn, RunInfo)> {
    let info = read_info(run)?;
    let mut vars = VarMap::new();
    let vb = VarBuilder::from_varmap(&vars, DType::F32, device);
    Mvcnn::new(info.model.clone(), vb)?;
    let path = run.join(BEST);
    if !path.exists() {
        return Err(TrainerError::config(
            &path.display().to_string(),
            "no checkpoint: the run has not finished an epoch",
        ));
    }
    vars.load(&path)?;
    // Built again on the loaded variables: batch normalisation copies its running statistics
    // when it is built, so the first build still holds the initial ones.
    let vb = VarBuilder::from_varmap(&vars, DType::F32, device);
    let model = Mvcnn::new(info.model.clone(), vb)?;
    Ok((model, info))
}

/// Every figure of one evaluation.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Evaluation {
    /// Split evaluated.
    pub split: String,
    /// Task.
    pub task: Task,
    /// How the model was trained.
    pub trained_views: ViewMode,
    /// What its outputs were trained towards (runs from before the field: nominal). Every
    /// figure is against the nominal labels whatever this is; [`Evaluation::calibration`]
    /// adds `p_safe`.
    #[serde(default)]
    pub trained_target: TargetKind,
    /// The multi-view network's calibration, for the binary tasks (`agnostic`, `directions`;
    /// `None` for `directions-continuous`): ECE against the nominal labels, and ECE and Brier
    /// score against `p_safe` when every scored label carries one.
    #[serde(default)]
    pub calibration: Option<Calibration>,
    /// All views at once, max-pooled (MVCNN).
    pub multi_view: Report,
    /// Mean of the single-view predictions over the views.
    pub mean_aggregation: Report,
    /// Camera `k` alone, per camera.
    pub single_view: Vec<Report>,
    /// Index of the best camera in `single_view` (by the task's selection figure).
    pub best_single_view: usize,
    /// The geometry-based baseline ([`crate::geometry`]): labels from the settled poses alone.
    pub geometry: Report,
    /// The simulation-based baseline at each perception-noise level, when the caller ran it
    /// (`farm eval` does; it needs the labeller, which this crate does not link).
    #[serde(default)]
    pub simulation: Vec<NamedReport>,
    /// Random Assignment, mean of 100 assignments.
    pub random: Report,
    /// Pick Any.
    pub pick_any: Report,
}

/// The geometry-based baseline's prediction for a scenario, laid out as the task's target.
fn geometry_row(task: Task, s: &Sample) -> Vec<f32> {
    let g = SupportGraph::new(&s.blocks);
    let target = s.label.target as usize;
    let b = |v: bool| f32::from(u8::from(v));
    if target >= s.blocks.len() {
        debug_assert!(false, "target {target} of {} blocks", s.blocks.len());
        return vec![0.0; if task == Task::Agnostic { 1 } else { 5 }];
    }
    match task {
        Task::Agnostic => vec![b(deletable(&g, target))],
        Task::Directions | Task::DirectionsContinuous => s
            .label
            .skill
            .iter()
            .flat_map(|k| &k.directions)
            .map(|d| b(direction_safe(&g, target, d.direction)))
            .collect(),
    }
}

/// The baselines alone, without a model: what `farm eval --task T` prints for a dataset.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Baselines {
    /// Split evaluated.
    pub split: String,
    /// Task.
    pub task: Task,
    /// Scenarios the task is scored on.
    pub samples: usize,
    /// The geometry-based baseline.
    pub geometry: Report,
    /// The simulation-based baseline per noise level, when the caller ran it.
    #[serde(default)]
    pub simulation: Vec<NamedReport>,
    /// Random Assignment, mean of 100 assignments.
    pub random: Report,
    /// Pick Any.
    pub pick_any: Report,
}

/// The error for a split with no scenario the task is scored on.
fn nothing_to_score(split: &str, task: Task) -> TrainerError {
    TrainerError::config(
        "split",
        format!(
            "the {split} split has no scenario the `{}` task is evaluated on",
            task.name()
        ),
    )
}

/// Scores the model-free baselines of `task` on `split` of `data`.
pub fn evaluate_baselines(data: &Location, split: &str, task: Task) -> Result<Baselines> {
    let loader = open_split(data, split, 0, 256)?;
    let (mut truth, mut geometry) = (Vec::new(), Vec::new());
    for s in loader.epoch(0)? {
        let s = s?;
        if let Some(t) = target(task, TargetKind::Nominal, &s.label)? {
            geometry.push(geometry_row(task, &s));
            truth.push(t);
        }
    }
    if truth.is_empty() {
        return Err(nothing_to_score(split, task));
    }
    Ok(Baselines {
        split: split.into(),
        task,
        samples: truth.len(),
        geometry: report(&truth, &geometry),
        simulation: Vec::new(),
        random: random_assignment(&truth, task == Task::DirectionsContinuous, 100, 0),
        pick_any: pick_any(&truth),
    })
}

/// One row of a table: a method's name and its figures.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct NamedReport {
    /// The method, e.g. `simulation-based (σ 2.50 mm, 2.0°, 5 % missed)`.
    pub name: String,
    /// Its figures.
    pub report: Report,
}

/// Evaluates `model` on `split` of `data`.
pub fn evaluate(
    model: &Mvcnn,
    info: &RunInfo,
    data: &Location,
    split: &str,
    device: &Device,
) -> Result<Evaluation> {
    let task = model.config().task;
    let loader = open_split(data, split, 0, 256)?;
    let mut truth: Vec<Vec<f32>> = Vec::new();
    let mut multi: Vec<Vec<f32>> = Vec::new();
    let mut mean: Vec<Vec<f32>> = Vec::new();
    let mut single: Vec<(Rows, Rows)> = Vec::new();
    let mut geometry: Rows = Vec::new();
    // Per scored scenario, in `truth`'s order: its `p_safe` target, when its labels carry one.
    let mut soft: Vec<Option<Vec<f32>>> = Vec::new();
    let binary = task != Task::DirectionsContinuous;
    let mut chunk: Vec<(Sample, Vec<f32>)> = Vec::new();
    let mut flush = |chunk: &mut Vec<(Sample, Vec<f32>)>| -> Result<()> {
        if chunk.is_empty() {
            return Ok(());
        }
        let rows = multi_view_rows(chunk);
        multi.extend(predict_rows(model, &stack(&rows, device)?)?);
        // One row per (scenario, view) through the same network.
        let per_view = single_view_rows(chunk);
        let preds = predict_rows(model, &stack(&per_view, device)?)?;
        let mut at = 0;
        for (s, t) in chunk.iter() {
            let v = s.view_count();
            let mine = &preds[at..at + v];
            at += v;
            let k = t.len();
            mean.push(
                (0..k)
                    .map(|j| mine.iter().map(|p| p[j]).sum::<f32>() / v as f32)
                    .collect(),
            );
            if single.len() < v {
                single.resize(v, (Vec::new(), Vec::new()));
            }
            for (cam, p) in mine.iter().enumerate() {
                single[cam].0.push(t.clone());
                single[cam].1.push(p.clone());
            }
            geometry.push(geometry_row(task, s));
            truth.push(t.clone());
        }
        chunk.clear();
        Ok(())
    };
    for s in loader.epoch(0)? {
        let s = s?;
        if let Some(t) = target(task, TargetKind::Nominal, &s.label)? {
            if binary {
                // Absent `p_safe` is not an error here: the figures against it are left out.
                soft.push(target(task, TargetKind::PSafe, &s.label).ok().flatten());
            }
            chunk.push((s, t));
        }
        if chunk.len() == 64 {
            flush(&mut chunk)?;
        }
    }
    flush(&mut chunk)?;
    if truth.is_empty() {
        return Err(nothing_to_score(split, task));
    }
    // Scene types have different camera counts: camera k is scored on the scenarios that have it.
    let single_view: Vec<Report> = single.iter().map(|(t, p)| report(t, p)).collect();
    let best_single_view = (0..single_view.len())
        .max_by(|&a, &b| {
            selection_score(task, &single_view[a])
                .total_cmp(&selection_score(task, &single_view[b]))
        })
        .unwrap_or(0);
    Ok(Evaluation {
        split: split.into(),
        task,
        trained_views: info.train.views,
        trained_target: info.train.target,
        calibration: binary.then(|| {
            let soft: Option<Rows> = soft.into_iter().collect();
            calibration(&multi, &truth, soft.as_deref())
        }),
        multi_view: report(&truth, &multi),
        mean_aggregation: report(&truth, &mean),
        single_view,
        best_single_view,
        geometry: report(&truth, &geometry),
        simulation: Vec::new(),
        random: random_assignment(&truth, task == Task::DirectionsContinuous, 100, 0),
        pick_any: pick_any(&truth),
    })
}
