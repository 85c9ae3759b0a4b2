//! Samples to model inputs and back: which scenarios a task learns from, their targets,
//! stacking views into one `[B, V, 5, H, W]` tensor, and a stacked batch's predictions as rows
//! (the one prediction path of training's validation and of evaluation).

use candle_core::{Device, Tensor};
use farm_schemas::ScenarioLabel;

use crate::error::{Result, TrainerError};
use crate::model::{extend_scaled, Mvcnn, TargetKind, Task};
use crate::tensor::{Sample, ViewTensor, CHANNELS};

pub use farm_schemas::label::KNOWN_FRICTION;

/// The task's target for a scenario under `kind`, or `None` when the task does not learn from
/// it: the skill-specific tasks use only scenarios whose deletion is stable (§4.2.2 — the others
/// are unsafe in every direction by construction) and that carry directional labels.
///
/// [`TargetKind::Nominal`]: the nominal labels, 0 or 1 (the deletion's `stable`; each
/// direction's known-friction `safe`), or each direction's `continuous` value.
/// [`TargetKind::PSafe`]: the same scenarios (the nominal deletion still decides which the
/// directional tasks keep), each output the `p_safe` of the label the nominal target reads; a
/// label without one is [`TrainerError::NoPSafe`] naming the scenario. `directions-continuous`
/// has no `p_safe` target (its target is already a fraction: the mean over the frictions) and
/// is refused.
pub fn target(task: Task, kind: TargetKind, label: &ScenarioLabel) -> Result<Option<Vec<f32>>> {
    let b = |v: bool| f32::from(u8::from(v));
    let p_safe = |p: Option<f64>, what: &dyn Fn() -> String| -> Result<f32> {
        p.map(|p| p as f32).ok_or_else(|| TrainerError::NoPSafe {
            at: format!("{}, target {}", label.scene, label.target),
            what: what(),
        })
    };
    kind.check(task)?;
    match task {
        Task::Agnostic => Ok(Some(vec![match kind {
            TargetKind::Nominal => b(label.agnostic.stable),
            TargetKind::PSafe => p_safe(label.agnostic.p_safe, &|| "the deletion label".into())?,
        }])),
        Task::Directions | Task::DirectionsContinuous => {
            if !label.agnostic.stable {
                return Ok(None);
            }
            let Some(skill) = label.skill.as_ref() else {
                return Ok(None);
            };
            let mut out = Vec::with_capacity(5);
            for d in &skill.directions {
                out.push(match task {
                    Task::Directions => {
                        let Some(o) = d.outcomes.iter().find(|o| o.friction == KNOWN_FRICTION)
                        else {
                            return Ok(None);
                        };
                        match kind {
                            TargetKind::Nominal => b(o.safe),
                            TargetKind::PSafe => p_safe(o.p_safe, &|| {
                                format!(
                                    "the {} pull at {} friction",
                                    d.direction.as_str(),
                                    KNOWN_FRICTION.as_str()
                                )
                            })?,
                        }
                    }
                    _ => d.continuous as f32,
                });
            }
            Ok((out.len() == 5).then_some(out))
        }
    }
}

/// [`target`] of a sample; a missing `p_safe` names the shard and position too.
pub fn sample_target(task: Task, kind: TargetKind, s: &Sample) -> Result<Option<Vec<f32>>> {
    target(task, kind, &s.label).map_err(|e| match e {
        TrainerError::NoPSafe { at, what } => TrainerError::NoPSafe {
            at: format!("{} #{} ({at})", s.shard, s.index),
            what,
        },
        other => other,
    })
}

/// Whether the labels `task` learns from a scenario are flagged borderline (a deciding
/// magnitude within `label.borderline_ratio` of its threshold, or the MuJoCo referee
/// disagreed): the deletion label for `agnostic`, the known-friction outcomes for
/// `directions`, any outcome for `directions-continuous`.
pub fn borderline(task: Task, label: &ScenarioLabel) -> bool {
    let outcomes = || {
        label
            .skill
            .iter()
            .flat_map(|s| &s.directions)
            .flat_map(|d| &d.outcomes)
    };
    match task {
        Task::Agnostic => label.agnostic.borderline,
        Task::Directions => outcomes().any(|o| o.friction == KNOWN_FRICTION && o.borderline),
        Task::DirectionsContinuous => outcomes().any(|o| o.borderline),
    }
}

/// Model inputs for a group of rows, each a list of views of one scenario.
pub struct Batch {
    /// `[B, V, 5, H, W]`, scaled for the network.
    pub views: Tensor,
    /// `[B, outputs]`.
    pub targets: Tensor,
    /// The same targets as rows (for metrics).
    pub truth: Vec<Vec<f32>>,
}

/// Stacks rows of views with their targets. Rows with fewer views than the longest are padded
/// by repeating their own views: the element-wise max over a multiset of views equals the max
/// over its distinct views, so padding changes nothing the network computes.
pub fn stack(rows: &[(Vec<ViewTensor<'_>>, Vec<f32>)], device: &Device) -> Result<Batch> {
    let Some((first, _)) = rows.first() else {
        return Err(TrainerError::config("batch", "no scenarios to stack"));
    };
    let (w, h) = first
        .first()
        .map(|v| (v.width, v.height))
        .ok_or_else(|| TrainerError::config("views", "a scenario has no views"))?;
    let v_max = rows.iter().map(|(v, _)| v.len()).max().unwrap_or(1);
    let per_view = CHANNELS * w * h;
    let mut data = Vec::with_capacity(rows.len() * v_max * per_view);
    let mut truth = Vec::with_capacity(rows.len());
    for (views, t) in rows {
        if views.is_empty() {
            return Err(TrainerError::config("views", "a scenario has no views"));
        }
        for k in 0..v_max {
            let v = views[k % views.len()];
            if (v.width, v.height) != (w, h) {
                return Err(TrainerError::config(
                    "views",
                    format!(
                        "views of {}×{} and {w}×{h} px in one batch: a dataset must use one size",
                        v.width, v.height
                    ),
                ));
            }
            extend_scaled(&mut data, v.rgbdm);
        }
        truth.push(t.clone());
    }
    let outputs = truth[0].len();
    let flat: Vec<f32> = truth.iter().flatten().copied().collect();
    Ok(Batch {
        views: Tensor::from_vec(data, (rows.len(), v_max, CHANNELS, h, w), device)?,
        targets: Tensor::from_vec(flat, (rows.len(), outputs), device)?,
        truth,
    })
}

/// Rows for multi-view training: one per scenario, all its views.
pub fn multi_view_rows(samples: &[(Sample, Vec<f32>)]) -> Vec<(Vec<ViewTensor<'_>>, Vec<f32>)> {
    samples
        .iter()
        .map(|(s, t)| (s.views().collect(), t.clone()))
        .collect()
}

/// Rows for single-view training: one per (scenario, view).
pub fn single_view_rows(samples: &[(Sample, Vec<f32>)]) -> Vec<(Vec<ViewTensor<'_>>, Vec<f32>)> {
    samples
        .iter()
        .flat_map(|(s, t)| s.views().map(move |v| (vec![v], t.clone())))
        .collect()
}

/// Predictions in [0, 1] of a stacked batch, as rows.
pub fn predict_rows(model: &Mvcnn, batch: &Batch) -> Result<Vec<Vec<f32>>> {
    Ok(model.predict(&batch.views)?.to_vec2::<f32>()?)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use farm_schemas::{
        Direction, DirectionLabel, ExtractionOutcome, Friction, SceneId, SceneKey, SceneKind,
        SkillLabels,
    };

    /// A Jenga label, every direction safe; flags borderline where asked (other modules' tests
    /// use it too).
    pub(crate) fn label(
        agnostic_borderline: bool,
        borderline_at: Option<Friction>,
    ) -> ScenarioLabel {
        let directions = Direction::ALL
            .into_iter()
            .map(|direction| DirectionLabel {
                direction,
                outcomes: Friction::ALL
                    .into_iter()
                    .map(|friction| ExtractionOutcome {
                        friction,
                        mu: 0.5,
                        safe: true,
                        max_displacement_m: 0.0,
                        effect: vec![],
                        borderline: direction == Direction::Fw && Some(friction) == borderline_at,
                        skewed_displacement_m: None,
                        load_share: None,
                        p_safe: None,
                    })
                    .collect(),
                continuous: 1.0,
            })
            .collect();
        ScenarioLabel {
            scene: SceneId(0),
            key: SceneKey {
                kind: SceneKind::Jenga,
                param: 5,
                ordinal: 0,
            },
            name: None,
            target: 0,
            num_blocks: 2,
            agnostic: farm_schemas::AgnosticLabel {
                stable: true,
                max_corner_displacement_m: 0.0,
                peak_dv_mps: 0.0,
                effect: vec![],
                borderline: agnostic_borderline,
                p_safe: None,
            },
            skill: Some(SkillLabels { directions }),
            extraction: farm_schemas::ExtractionModel::default(),
            cross_check: None,
        }
    }

    #[test]
    fn each_task_looks_at_the_borderline_flags_of_the_labels_it_learns() {
        let clean = label(false, None);
        assert!(!borderline(Task::Agnostic, &clean));
        assert!(!borderline(Task::Directions, &clean));
        assert!(!borderline(Task::DirectionsContinuous, &clean));
        let deletion = label(true, None);
        assert!(borderline(Task::Agnostic, &deletion));
        assert!(!borderline(Task::Directions, &deletion));
        // A borderline outcome at low friction: the known-friction task does not learn it.
        let low = label(false, Some(Friction::Low));
        assert!(!borderline(Task::Directions, &low));
        assert!(borderline(Task::DirectionsContinuous, &low));
        let high = label(false, Some(KNOWN_FRICTION));
        assert!(borderline(Task::Directions, &high));
        assert!(!borderline(Task::Agnostic, &high));
    }
    /// `label(false, None)` with `p_safe` on the deletion and on every outcome: the outcome
    /// of direction k at friction f gets `0.1 · (k + 1) + 0.01 · f` (f: 0 low, 1 medium, 2
    /// high), so the known-friction ones read 0.12, 0.22, …, 0.52.
    fn with_p_safe(agnostic: f64) -> ScenarioLabel {
        let mut l = label(false, None);
        l.agnostic.p_safe = Some(agnostic);
        for (k, d) in l
            .skill
            .iter_mut()
            .flat_map(|s| &mut s.directions)
            .enumerate()
        {
            for (f, o) in d.outcomes.iter_mut().enumerate() {
                o.p_safe = Some(0.1 * (k + 1) as f64 + 0.01 * f as f64);
            }
        }
        l
    }

    #[test]
    fn p_safe_targets_are_the_labels_p_safe_and_their_absence_is_an_error() {
        let l = with_p_safe(0.375);
        assert_eq!(
            target(Task::Agnostic, TargetKind::Nominal, &l).unwrap(),
            Some(vec![1.0])
        );
        assert_eq!(
            target(Task::Agnostic, TargetKind::PSafe, &l).unwrap(),
            Some(vec![0.375])
        );
        assert_eq!(
            target(Task::Directions, TargetKind::Nominal, &l).unwrap(),
            Some(vec![1.0; 5])
        );
        let d = target(Task::Directions, TargetKind::PSafe, &l)
            .unwrap()
            .unwrap();
        let want = [0.12f32, 0.22, 0.32, 0.42, 0.52];
        assert!(
            d.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-6),
            "the known-friction (high) outcomes' p_safe: {d:?}"
        );
        // An unstable deletion: the directional tasks skip the scenario under either target.
        let mut unstable = with_p_safe(0.5);
        unstable.agnostic.stable = false;
        assert_eq!(
            target(Task::Directions, TargetKind::PSafe, &unstable).unwrap(),
            None
        );

        // Without an ensemble: an error naming the scenario and how to turn it on.
        let bare = label(false, None);
        for task in [Task::Agnostic, Task::Directions] {
            let err = target(task, TargetKind::PSafe, &bare).unwrap_err();
            let msg = err.to_string();
            assert!(matches!(err, TrainerError::NoPSafe { .. }), "{msg}");
            assert!(
                msg.contains("scene-0, target 0") && msg.contains("rollouts > 0"),
                "{msg}"
            );
        }
        // One outcome missing its p_safe is enough, and the message names it.
        let mut one = with_p_safe(0.5);
        if let Some(s) = one.skill.as_mut() {
            s.directions[3].outcomes[2].p_safe = None;
        }
        let msg = target(Task::Directions, TargetKind::PSafe, &one)
            .unwrap_err()
            .to_string();
        assert!(msg.contains("the LF pull at high friction"), "{msg}");
        // The agnostic task reads the deletion's p_safe only.
        assert!(target(Task::Agnostic, TargetKind::PSafe, &one).is_ok());
        // directions-continuous has no p_safe target.
        assert!(matches!(
            target(Task::DirectionsContinuous, TargetKind::PSafe, &l),
            Err(TrainerError::Config { field, .. }) if field == "target"
        ));
    }
}
