//! P(safe): how sure a label is, from perturbed rollouts (`LabelConfig::ensemble`; docs/labels.md
//! "P(safe)"). Each rollout is the scene as generated with what a camera cannot see drawn
//! anew — every block's extents cut by up to the tolerance, its friction scaled, its position
//! offset within the room the cut leaves — re-settled and judged as the nominal scene is
//! (deletion, and the 5 × 3 pulls where the nominal scenario has them), each experiment run
//! only until its verdict is decided (`physics::Until::Verdict`). A label's `p_safe` is
//! the fraction of the settled rollouts in which it is safe. The draws come from the scene's own
//! random stream (job seed, scene key, rollout), so `p_safe` does not depend on threads or
//! workers; the nominal labels are untouched, except that a label whose rollouts split is
//! borderline.

use farm_plan::config::{EnsembleConfig, LabelConfig, PhysicsConfig};
use farm_plan::SceneOutcome;
use farm_schemas::rng::{Purpose, Stream};
use farm_schemas::{Block, ScenarioLabel, Scene};

use crate::physics::judge::skill_verdicts;
use crate::physics::{deletion, settle, SettleOutcome, SimWorld, Until};

/// Scene `scene` (as generated, before settling) with rollout `k`'s perturbations, and each
/// block's friction factor.
pub fn perturbed(
    scene: &Scene,
    seed: u64,
    k: u32,
    e: &EnsembleConfig,
    physics: &PhysicsConfig,
) -> (Scene, Vec<f64>) {
    let mut rng =
        Stream::for_scene_with(seed, scene.key, Purpose::Ensemble as u64, &[u64::from(k)]);
    let mut scales = Vec::with_capacity(scene.blocks.len());
    let blocks = scene
        .blocks
        .iter()
        .map(|b| {
            let cut = [0, 1, 2].map(|_| rng.uniform() * e.extent_tolerance_m);
            let size = [0, 1, 2].map(|i| (b.size[i] - cut[i]).max(b.size[i] * 0.5));
            // Within the footprint the cut frees, whatever the block's yaw: no new overlap.
            let room = (cut[0].min(cut[1]) / 2.0).min(e.pose_offset_m);
            let dx = rng.range(-room, room);
            let dy = rng.range(-room, room);
            let scale = 1.0 + rng.range(-e.friction_spread, e.friction_spread);
            scales.push(scale);
            // The mass follows the nominal block's: a cut of tenths of a millimetre is not a
            // lighter block a camera would notice, and keeping it isolates the contact geometry.
            Block {
                size,
                position: [
                    b.position[0] + dx,
                    b.position[1] + dy,
                    b.position[2] - cut[2] / 2.0,
                ],
                quaternion: b.quaternion,
                mass: Some(b.mass_kg()),
                friction: Some(b.friction.unwrap_or(physics.default_friction) * scale),
            }
        })
        .collect();
    (
        Scene {
            blocks,
            ..scene.clone()
        },
        scales,
    )
}

/// Safe counts of one rollout's labels, per scenario: the deletion, and the pulls in
/// direction-major, friction-minor order (empty where the nominal scenario has none).
fn rollout(
    scene: &Scene,
    scales: Vec<f64>,
    nominal: &[ScenarioLabel],
    physics: &PhysicsConfig,
    label: &LabelConfig,
) -> Option<Vec<(bool, Vec<bool>)>> {
    let mut sim = SimWorld::build(scene, physics);
    sim.set_friction_scales(scales);
    match settle(&mut sim, physics) {
        SettleOutcome::Settled { .. } => {}
        SettleOutcome::Rejected(_) => return None,
    }
    let mut out = Vec::with_capacity(nominal.len());
    for s in nominal {
        let target = s.target as usize;
        let deleted = deletion(&sim, target, physics, label, Until::Verdict)?;
        let pulls = match &s.skill {
            Some(_) => skill_verdicts(&sim, target, physics, label)?,
            None => Vec::new(),
        };
        out.push((deleted.stable, pulls));
    }
    Some(out)
}

/// The nominal `outcome` of `scene` (as generated) with `p_safe` on every label from
/// `label.ensemble.rollouts` rollouts; unchanged when the ensemble is off, the scene was
/// rejected, or no rollout settled.
pub fn with_p_safe(
    outcome: SceneOutcome,
    scene: &Scene,
    seed: u64,
    physics: &PhysicsConfig,
    label: &LabelConfig,
) -> SceneOutcome {
    let e = &label.ensemble;
    if e.is_off() {
        return outcome;
    }
    let SceneOutcome::Labelled {
        scene: settled,
        settle_steps,
        mut scenarios,
    } = outcome
    else {
        return outcome;
    };
    let mut safe_deletions = vec![0u32; scenarios.len()];
    let mut safe_pulls: Vec<Vec<u32>> = scenarios
        .iter()
        .map(|s| vec![0; s.skill.as_ref().map_or(0, |k| k.directions.len() * 3)])
        .collect();
    let mut settled_rollouts = 0u32;
    for k in 0..e.rollouts {
        let (p, scales) = perturbed(scene, seed, k, e, physics);
        let Some(r) = rollout(&p, scales, &scenarios, physics, label) else {
            continue;
        };
        settled_rollouts += 1;
        for (i, (deletion, pulls)) in r.into_iter().enumerate() {
            safe_deletions[i] += u32::from(deletion);
            for (c, safe) in safe_pulls[i].iter_mut().zip(pulls) {
                *c += u32::from(safe);
            }
        }
    }
    if settled_rollouts > 0 {
        let n = f64::from(settled_rollouts);
        for (i, s) in scenarios.iter_mut().enumerate() {
            let p = f64::from(safe_deletions[i]) / n;
            s.agnostic.p_safe = Some(p);
            s.agnostic.borderline |= EnsembleConfig::split(p);
            if let Some(skill) = s.skill.as_mut() {
                let outcomes = skill
                    .directions
                    .iter_mut()
                    .flat_map(|d| d.outcomes.iter_mut());
                for (o, &c) in outcomes.zip(&safe_pulls[i]) {
                    let p = f64::from(c) / n;
                    o.p_safe = Some(p);
                    o.borderline |= EnsembleConfig::split(p);
                }
            }
        }
    }
    SceneOutcome::Labelled {
        scene: settled,
        settle_steps,
        scenarios,
    }
}
