//! Evaluation as thesis §5.2–5.3 reports it, on one split: the multi-view network (MVCNN),
//! each single view through the same network, the post-training mean of the single-view
//! predictions (§3.1.2), and the Random Assignment and Pick Any baselines on the same labels;
//! for the binary tasks also the network's calibration (ECE, and against `p_safe` when the
//! split's labels carry it, ECE and Brier score), whatever target it was trained towards, and
//! its confusion matrix per output; every figure of the network and of the geometry-based
//! baseline again per (scene type, size parameter); and, on deletion, the thesis' SEA rule
//! beside the farm's balance rule. The rows it scored come back with it ([`Scored`], for the
//! scene bootstrap of [`crate::bootstrap`]). Owns loading a run's best model ([`load`]),
//! [`Evaluation`] and [`Baselines`]; uses [`crate::run`] and [`crate::run_dir`], never
//! [`crate::train`].

use std::collections::BTreeMap;
use std::path::Path;

use farm_dataset::Location;
use farm_schemas::SceneKind;

use candle_core::{DType, Device};
use candle_nn::{VarBuilder, VarMap};
use serde::{Deserialize, Serialize};

use crate::batch::{multi_view_rows, single_view_rows, stack, target};
use crate::error::{Result, TrainerError};
use crate::geometry::{deletable, direction_safe, sea_deletable, SupportGraph};
use crate::metrics::{
    calibration, class_stats, pick_any, random_assignment, report, Calibration, ClassStats, Report,
};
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

/// Whether a deletion model calls `s` unstable: its P(stable) under a half. What gates the
/// "every block above the target" effect-mask rule ([`crate::effect_run::Gate`]).
pub fn predicts_unstable(model: &Mvcnn, s: &Sample, device: &Device) -> Result<bool> {
    let rows = vec![(s.views().collect::<Vec<_>>(), vec![0.0f32])];
    let p = predict_rows(model, &stack(&rows, device)?)?;
    Ok(p.first().and_then(|r| r.first()).is_some_and(|&x| x < 0.5))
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
    /// The geometry-based baseline ([`crate::geometry`]): labels from the settled poses alone;
    /// on deletion the farm's balance rule ([`deletable`]), on directions "nothing rests on
    /// it, the path is clear" ([`direction_safe`]).
    pub geometry: Report,
    /// The thesis' SEA rule on deletion ([`sea_deletable`]: unsafe when anything rests on the
    /// target), for the agnostic task only (`None` for the directional tasks, whose geometry
    /// row already asks that nothing rests on the target).
    #[serde(default)]
    pub sea: Option<Report>,
    /// The simulation-based baseline at each perception-noise level, when the caller ran it
    /// (`farm eval` does; it needs the labeller, which this crate does not link).
    #[serde(default)]
    pub simulation: Vec<NamedReport>,
    /// Random Assignment, mean of 100 assignments.
    pub random: Report,
    /// Pick Any.
    pub pick_any: Report,
    /// The multi-view network's confusion matrix and per-class precision and recall, one per
    /// output, for the binary tasks (empty for `directions-continuous`).
    #[serde(default)]
    pub classes: Vec<ClassStats>,
    /// The multi-view network and the geometry-based baseline per (scene type, size
    /// parameter) present, in [`group_reports`]' order.
    #[serde(default)]
    pub by_param: Vec<GroupReport>,
    /// The rows scored, for a bootstrap over scenes (not serialised).
    #[serde(skip)]
    pub scored: Scored,
}

/// One (scene type, size parameter) stratum's figures.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct GroupReport {
    /// Scene type: `tower`, `clutter`, `jenga` (or `explicit`), [`SceneKind::as_str`].
    pub kind: String,
    /// The scene key's `param`: block count (Tower, Clutter) or layer count (Jenga); 0 for
    /// explicit scenes.
    pub param: u32,
    /// Scenarios scored in the stratum.
    pub samples: usize,
    /// The multi-view network (MVCNN). In [`Baselines`], which has no network, an empty
    /// report: `samples` 0, no per-output figures, every figure 0.
    pub multi_view: Report,
    /// The geometry-based baseline ([`Evaluation::geometry`]'s rule).
    pub geometry: Report,
}

/// The rows an evaluation scored, one entry per scenario in every field, in scored order (the
/// loader's epoch-0 order, filtered to the task's scenarios): what [`crate::bootstrap`] needs
/// to resample by scene. Predictions are in [0, 1], laid out as the task's target.
#[derive(Debug, Clone, Default)]
pub struct Scored {
    /// The scenario's scene id.
    pub scene: Vec<u64>,
    /// Its scene type ([`SceneKind::as_str`]).
    pub kind: Vec<String>,
    /// Its scene key's size parameter (block or layer count).
    pub param: Vec<u32>,
    /// The nominal target.
    pub truth: Vec<Vec<f32>>,
    /// The multi-view network's prediction (empty in [`Baselines`]).
    pub multi_view: Vec<Vec<f32>>,
    /// The geometry-based baseline's prediction.
    pub geometry: Vec<Vec<f32>>,
    /// The thesis' SEA rule's prediction (empty unless the task is agnostic).
    pub sea: Vec<Vec<f32>>,
}

impl Scored {
    /// Appends one scenario's identity, target and baseline rows.
    fn push(&mut self, task: Task, s: &Sample, truth: Vec<f32>) {
        let (geometry, sea) = geometry_rows(task, s);
        self.scene.push(s.label.scene.0);
        self.kind.push(s.label.key.kind.as_str().to_string());
        self.param.push(s.label.key.param);
        self.truth.push(truth);
        self.geometry.push(geometry);
        if let Some(sea) = sea {
            self.sea.push(sea);
        }
    }
}

/// Where a scene type's name sorts: [`SceneKind::ALL`]'s order (tower, clutter, jenga,
/// explicit), an unknown name after them.
fn kind_rank(kind: &str) -> usize {
    SceneKind::ALL
        .iter()
        .position(|k| k.as_str() == kind)
        .unwrap_or(SceneKind::ALL.len())
}

/// The multi-view network and the geometry-based baseline per (scene type, size parameter) of
/// `scored`, sorted by scene type ([`SceneKind::ALL`]'s order: tower, clutter, jenga,
/// explicit) then parameter. With no network rows (`scored.multi_view` empty, as in
/// [`Baselines`]) each group's `multi_view` is an empty report.
pub fn group_reports(scored: &Scored) -> Vec<GroupReport> {
    let mut groups: BTreeMap<(usize, &str, u32), Vec<usize>> = BTreeMap::new();
    for (i, (kind, &param)) in scored.kind.iter().zip(&scored.param).enumerate() {
        groups
            .entry((kind_rank(kind), kind.as_str(), param))
            .or_default()
            .push(i);
    }
    groups
        .into_iter()
        .map(|((_, kind, param), at)| {
            let pick = |rows: &[Vec<f32>]| -> Rows {
                at.iter().filter_map(|&i| rows.get(i).cloned()).collect()
            };
            let truth = pick(&scored.truth);
            GroupReport {
                kind: kind.to_string(),
                param,
                samples: at.len(),
                multi_view: if scored.multi_view.is_empty() {
                    report(&[], &[])
                } else {
                    report(&truth, &pick(&scored.multi_view))
                },
                geometry: report(&truth, &pick(&scored.geometry)),
            }
        })
        .collect()
}

/// The geometry-based baseline's prediction for a scenario, laid out as the task's target, and
/// for the agnostic task the thesis' SEA rule's too.
fn geometry_rows(task: Task, s: &Sample) -> (Vec<f32>, Option<Vec<f32>>) {
    let g = SupportGraph::new(&s.blocks);
    let target = s.label.target as usize;
    let b = |v: bool| f32::from(u8::from(v));
    let agnostic = task == Task::Agnostic;
    if target >= s.blocks.len() {
        debug_assert!(false, "target {target} of {} blocks", s.blocks.len());
        let none = vec![0.0; if agnostic { 1 } else { 5 }];
        return (none.clone(), agnostic.then_some(none));
    }
    match task {
        Task::Agnostic => (
            vec![b(deletable(&g, target))],
            Some(vec![b(sea_deletable(&g, target))]),
        ),
        Task::Directions | Task::DirectionsContinuous => (
            s.label
                .skill
                .iter()
                .flat_map(|k| &k.directions)
                .map(|d| b(direction_safe(&g, target, d.direction)))
                .collect(),
            None,
        ),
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
    /// The geometry-based baseline ([`Evaluation::geometry`]'s rule).
    pub geometry: Report,
    /// The thesis' SEA rule, for the agnostic task only ([`Evaluation::sea`]).
    #[serde(default)]
    pub sea: Option<Report>,
    /// The simulation-based baseline per noise level, when the caller ran it.
    #[serde(default)]
    pub simulation: Vec<NamedReport>,
    /// Random Assignment, mean of 100 assignments.
    pub random: Report,
    /// Pick Any.
    pub pick_any: Report,
    /// The geometry-based baseline per (scene type, size parameter), each group's
    /// `multi_view` an empty report (there is no network here).
    #[serde(default)]
    pub by_param: Vec<GroupReport>,
    /// The rows scored, `multi_view` empty (not serialised).
    #[serde(skip)]
    pub scored: Scored,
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
    let mut scored = Scored::default();
    for s in loader.epoch(0)? {
        let s = s?;
        if let Some(t) = target(task, TargetKind::Nominal, &s.label)? {
            scored.push(task, &s, t);
        }
    }
    let truth = &scored.truth;
    if truth.is_empty() {
        return Err(nothing_to_score(split, task));
    }
    Ok(Baselines {
        split: split.into(),
        task,
        samples: truth.len(),
        geometry: report(truth, &scored.geometry),
        sea: (task == Task::Agnostic).then(|| report(truth, &scored.sea)),
        simulation: Vec::new(),
        random: random_assignment(truth, task == Task::DirectionsContinuous, 100, 0),
        pick_any: pick_any(truth),
        by_param: group_reports(&scored),
        scored,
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
    // Identity, truth, geometry and SEA rows per scored scenario; the network's rows below.
    let mut scored = Scored::default();
    let mut multi: Vec<Vec<f32>> = Vec::new();
    let mut mean: Vec<Vec<f32>> = Vec::new();
    let mut single: Vec<(Rows, Rows)> = Vec::new();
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
            scored.push(task, s, t.clone());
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
    scored.multi_view = multi;
    let truth = &scored.truth;
    let multi = &scored.multi_view;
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
            calibration(multi, truth, soft.as_deref())
        }),
        multi_view: report(truth, multi),
        mean_aggregation: report(truth, &mean),
        single_view,
        best_single_view,
        geometry: report(truth, &scored.geometry),
        sea: (task == Task::Agnostic).then(|| report(truth, &scored.sea)),
        simulation: Vec::new(),
        random: random_assignment(truth, task == Task::DirectionsContinuous, 100, 0),
        pick_any: pick_any(truth),
        classes: if binary {
            class_stats(truth, multi)
        } else {
            Vec::new()
        },
        by_param: group_reports(&scored),
        scored,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scored(rows: &[(&str, u32, f32, f32, f32)]) -> Scored {
        let mut s = Scored::default();
        for (i, &(kind, param, t, m, g)) in rows.iter().enumerate() {
            s.scene.push(i as u64);
            s.kind.push(kind.into());
            s.param.push(param);
            s.truth.push(vec![t]);
            s.multi_view.push(vec![m]);
            s.geometry.push(vec![g]);
        }
        s
    }

    #[test]
    fn group_reports_are_per_kind_and_param_in_job_order() {
        let mut s = scored(&[
            ("jenga", 6, 1.0, 1.0, 0.0),
            ("tower", 3, 1.0, 1.0, 1.0),
            ("clutter", 2, 0.0, 0.0, 0.0),
            ("jenga", 5, 1.0, 0.0, 1.0),
            ("tower", 3, 0.0, 0.0, 1.0),
            ("jenga", 6, 0.0, 0.0, 0.0),
        ]);
        let g = group_reports(&s);
        let keys: Vec<(&str, u32, usize)> = g
            .iter()
            .map(|r| (r.kind.as_str(), r.param, r.samples))
            .collect();
        assert_eq!(
            keys,
            [
                ("tower", 3, 2),
                ("clutter", 2, 1),
                ("jenga", 5, 1),
                ("jenga", 6, 2)
            ]
        );
        // Tower 3: network right on both, geometry wrong on the unsafe one.
        assert_eq!(g[0].multi_view.mean_f1, 1.0);
        assert_eq!(g[0].multi_view.samples, 2);
        assert!((g[0].geometry.mean_f1 - 0.5 * (2.0 / 3.0)).abs() < 1e-12);
        // Jenga 6: geometry misses the safe one; the network gets both.
        assert_eq!(g[3].multi_view.mean_f1, 1.0);
        assert!((g[3].geometry.mean_f1 - 0.5 * (2.0 / 3.0)).abs() < 1e-12);
        // Without network rows the group's network report is empty.
        s.multi_view.clear();
        let g = group_reports(&s);
        assert_eq!(g[0].multi_view.samples, 0);
        assert!(g[0].multi_view.f1.is_empty());
        assert_eq!(g[0].geometry.samples, 2);
        assert!(group_reports(&Scored::default()).is_empty());
    }

    #[test]
    fn evaluations_written_before_the_new_fields_still_read() {
        let r = report(&[vec![1.0]], &[vec![1.0]]);
        let old = serde_json::json!({
            "split": "test", "task": "agnostic", "trained_views": "multi",
            "multi_view": r, "mean_aggregation": r, "single_view": [r], "best_single_view": 0,
            "geometry": r, "random": r, "pick_any": r,
        });
        let e: Evaluation = serde_json::from_value(old).unwrap();
        assert!(e.sea.is_none() && e.classes.is_empty() && e.by_param.is_empty());
        assert!(e.scored.truth.is_empty());
        let old = serde_json::json!({
            "split": "test", "task": "agnostic", "samples": 1,
            "geometry": r, "random": r, "pick_any": r,
        });
        let b: Baselines = serde_json::from_value(old).unwrap();
        assert!(b.sea.is_none() && b.by_param.is_empty());
        // And the new ones are written, `scored` not.
        let json = serde_json::to_value(&e).unwrap();
        for key in ["sea", "classes", "by_param"] {
            assert!(json.get(key).is_some(), "{key}: {json}");
        }
        assert!(json.get("scored").is_none());
    }
}
