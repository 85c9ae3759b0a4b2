//! Labelling one scene: generate (or take) it, settle it once, then run every scenario's
//! deletion and, when asked, the 5 × 3 extractions on forks of the settled world; then, with
//! an ensemble, each label's `p_safe` (`crate::ensemble`).

use farm_schemas::{
    Direction, DirectionLabel, ExtractionOutcome, Friction, RejectReason, ScenarioLabel, Scene,
    SkillLabels,
};

use crate::physics::{
    delete_and_measure, extract_and_measure, extract_skewed, extraction_verdict, held_load_shares,
    settle, SettleOutcome, SimWorld,
};
use crate::scenes;
use farm_plan::config::{LabelConfig, PhysicsConfig, SkillMode};
use farm_plan::spec::{GenSpec, SceneSource};

use farm_plan::SceneOutcome;

/// Labels one scene of a job; a pure function of the spec and the source. Skill-specific labels
/// follow `spec.label.skill_mode` and `spec.skill_scenes_per_param`.
pub fn label_source(spec: &GenSpec, source: &SceneSource) -> SceneOutcome {
    let scene = match source {
        SceneSource::Generated(id, key) => {
            match scenes::generate(spec.seed, *id, *key, &spec.noise, &spec.physics) {
                Ok(s) => s,
                Err(reason) => {
                    return SceneOutcome::Rejected {
                        id: *id,
                        key: *key,
                        reason,
                    }
                }
            }
        }
        SceneSource::Explicit(s) => s.clone(),
    };
    let skill = spec.skill_selected(scene.key);
    let outcome = label_scene(&scene, &spec.physics, &spec.label, skill);
    let outcome =
        crate::ensemble::with_p_safe(outcome, &scene, spec.seed, &spec.physics, &spec.label);
    if spec.cross_check_selected(scene.key) {
        crate::referee::cross_check_outcome(outcome, &spec.physics, &spec.label)
    } else {
        outcome
    }
}

/// Settles `scene` and labels every scenario. `skill` turns on the directional labels (subject
/// to `label.skill_mode`).
pub fn label_scene(
    scene: &Scene,
    physics: &PhysicsConfig,
    label: &LabelConfig,
    skill: bool,
) -> SceneOutcome {
    let rejected = |reason| SceneOutcome::Rejected {
        id: scene.id,
        key: scene.key,
        reason,
    };
    let mut sim = SimWorld::build(scene, physics);
    if crate::failpoint::hit(crate::failpoint::Stage::Label, scene.id)
        == Some(crate::failpoint::Fault::BlowUp)
    {
        sim.launch(0, 1000.0);
    }
    let settle_steps = match settle(&mut sim, physics) {
        SettleOutcome::Settled { steps, .. } => steps,
        SettleOutcome::Rejected(reason) => return rejected(reason),
    };
    let mut scenarios = Vec::with_capacity(scene.blocks.len());
    for target in 0..scene.blocks.len() {
        let Some(agnostic) = delete_and_measure(&sim, target, physics, label) else {
            return rejected(RejectReason::PhysicsBlowUp);
        };
        let wanted = match label.skill_mode {
            SkillMode::Off => false,
            SkillMode::All => skill,
            SkillMode::AgnosticStable => skill && agnostic.stable,
        };
        let skill_labels = if wanted {
            match skill_labels(&sim, target, physics, label) {
                Some(s) => Some(s),
                None => return rejected(RejectReason::PhysicsBlowUp),
            }
        } else {
            None
        };
        scenarios.push(ScenarioLabel {
            scene: scene.id,
            key: scene.key,
            name: scene.name.clone(),
            target: target as u32,
            num_blocks: scene.blocks.len() as u32,
            agnostic,
            skill: skill_labels,
            extraction: label.extraction,
            cross_check: None,
        });
    }
    SceneOutcome::Labelled {
        scene: Scene {
            blocks: sim.blocks_at_current_pose(&scene.blocks),
            ..scene.clone()
        },
        settle_steps,
        scenarios,
    }
}

/// The load-share rule's shares for `target`, per friction (they do not depend on the
/// direction); empty with the rule off.
fn load_shares(
    settled: &SimWorld,
    target: usize,
    physics: &PhysicsConfig,
    label: &LabelConfig,
) -> Vec<Vec<(u32, f64)>> {
    match label.load_share_cut() {
        Some(_) => Friction::ALL
            .iter()
            .map(|&f| held_load_shares(settled, target, label.mu(f), physics))
            .collect(),
        None => Vec::new(),
    }
}

/// Whether each of the 5 directions × 3 frictions (direction-major) is safe for `target`,
/// each decided as cheaply as its verdict allows (an ensemble rollout): a sideways pull the
/// load-share rule already calls unsafe is not simulated, and a pull stops once a block is
/// clearly displaced (`extraction_verdict`). No friction-skew runs: they only mark labels
/// borderline. `None` if a simulation blew up.
pub(crate) fn skill_verdicts(
    settled: &SimWorld,
    target: usize,
    physics: &PhysicsConfig,
    label: &LabelConfig,
) -> Option<Vec<bool>> {
    let shares = load_shares(settled, target, physics, label);
    let mut out = Vec::with_capacity(Direction::ALL.len() * Friction::ALL.len());
    for direction in Direction::ALL {
        for friction in Friction::ALL {
            let dragged = match (label.load_share_cut(), shares.get(friction as usize)) {
                (Some(cut), Some(s)) if direction != Direction::Up => {
                    s.iter().any(|(_, v)| *v >= cut)
                }
                _ => false,
            };
            let mu = label.mu(friction);
            out.push(
                !dragged && extraction_verdict(settled, target, direction, mu, physics, label)?,
            );
        }
    }
    Some(out)
}

/// The 5 directions × 3 frictions for one target.
pub fn skill_labels(
    settled: &SimWorld,
    target: usize,
    physics: &PhysicsConfig,
    label: &LabelConfig,
) -> Option<SkillLabels> {
    let shares = load_shares(settled, target, physics, label);
    let mut directions = Vec::with_capacity(Direction::ALL.len());
    for direction in Direction::ALL {
        let mut outcomes = Vec::with_capacity(Friction::ALL.len());
        for friction in Friction::ALL {
            let mu = label.mu(friction);
            let mut m = extract_and_measure(settled, target, direction, mu, physics, label)?;
            // Lifting carries what rests on the target whatever its share: sideways only.
            let load_share = match (label.load_share_cut(), shares.get(friction as usize)) {
                (Some(cut), Some(s)) if direction != Direction::Up => {
                    m.effect
                        .extend(s.iter().filter(|(_, v)| *v >= cut).map(|(j, _)| *j));
                    m.effect.sort_unstable();
                    m.effect.dedup();
                    Some(s.iter().map(|(_, v)| *v).fold(0.0, f64::max))
                }
                _ => None,
            };
            let mut skewed = Vec::with_capacity(2);
            for pair in label.skewed_frictions(mu) {
                let s = extract_skewed(settled, target, direction, pair, physics, label)?;
                skewed.push(s.max_displacement_m);
            }
            let mut outcome = ExtractionOutcome {
                friction,
                mu,
                safe: m.effect.is_empty(),
                max_displacement_m: m.max_displacement_m,
                borderline: false,
                effect: m.effect,
                skewed_displacement_m: <[f64; 2]>::try_from(skewed).ok(),
                load_share,
                p_safe: None,
            };
            outcome.borderline = label.extraction_in_band(&outcome)
                || !outcome.skew_robust(label.extraction_threshold_m);
            outcomes.push(outcome);
        }
        let continuous = outcomes.iter().filter(|o| o.safe).count() as f64 / outcomes.len() as f64;
        directions.push(DirectionLabel {
            direction,
            outcomes,
            continuous,
        });
    }
    Some(SkillLabels { directions })
}
