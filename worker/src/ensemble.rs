//! P(safe): how sure a label is, from perturbed rollouts (`LabelConfig::ensemble`; docs/labels.md
//! "P(safe)"). Each rollout is the scene as generated with what a camera cannot see drawn
//! anew — every block's extents cut by up to the tolerance, its friction scaled, its position
//! offset within the room the cut leaves — and the load split a solver gives the held target
//! drawn too (the load-share rule's margin), re-settled and judged as the nominal scene is
//! (deletion, and the 5 × 3 pulls where the nominal scenario has them), each experiment run
//! only until its verdict is decided (`physics::Until::Verdict`); the first
//! `mujoco_rollouts` are judged in MuJoCo too (the referee, from the poses Rapier settled
//! them to). A label's `p_safe` is the fraction of the settled rollouts in which it is safe,
//! per engine, the engines' fractions averaged. The draws come from the scene's own
//! random stream (job seed, scene key, rollout), so `p_safe` does not depend on threads or
//! workers; the nominal labels are untouched, except that a label whose rollouts split is
//! borderline.

use farm_plan::config::{EnsembleConfig, LabelConfig, PhysicsConfig};
use farm_plan::SceneOutcome;
use farm_schemas::rng::{Purpose, Stream};
use farm_schemas::{Block, ScenarioLabel, Scene};

use crate::physics::judge::skill_verdicts;
use crate::physics::{deletion, settle, SettleOutcome, SimWorld, Until};
use crate::referee::Referee;

/// One rollout's draws: the scene, each block's friction factor, and the load split (the
/// load-share margin it judges at).
#[derive(Debug, Clone)]
pub struct Rollout {
    /// The scene as generated, each block perturbed.
    pub scene: Scene,
    /// Each block's friction factor.
    pub friction_scales: Vec<f64>,
    /// The load-share margin this rollout judges the rule at (`EnsembleConfig::margin_spread`).
    pub margin: f64,
}

/// Scene `scene` (as generated, before settling) with rollout `k`'s perturbations, for a
/// nominal load-share margin `margin`.
pub fn perturbed(
    scene: &Scene,
    seed: u64,
    k: u32,
    e: &EnsembleConfig,
    physics: &PhysicsConfig,
    margin: f64,
) -> Rollout {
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
    // Drawn after every block's, so the blocks' draws are those of a spec without it.
    let margin = e.rollout_margin(margin, rng.uniform());
    Rollout {
        scene: Scene {
            blocks,
            ..scene.clone()
        },
        friction_scales: scales,
        margin,
    }
}

/// One rollout's verdicts per scenario: the deletion, and the pulls in direction-major,
/// friction-minor order (empty where the nominal scenario has none); for a MuJoCo verdict,
/// `None` where MuJoCo could not judge.
type Verdicts<T> = Vec<(T, Vec<T>)>;

/// One rollout judged in Rapier, and the world it settled to (`None` when it did not settle
/// or a simulation blew up).
fn rollout(
    r: &Rollout,
    nominal: &[ScenarioLabel],
    physics: &PhysicsConfig,
    label: &LabelConfig,
) -> Option<(Verdicts<bool>, SimWorld)> {
    let mut sim = SimWorld::build(&r.scene, physics);
    sim.set_friction_scales(r.friction_scales.clone());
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
    Some((out, sim))
}

/// The same rollout judged in MuJoCo (the referee, `EnsembleConfig::mujoco_rollouts`), from
/// the poses Rapier settled it to, by displacement alone as the referee judges; `None` when
/// MuJoCo cannot reproduce the settled scene.
fn mujoco_rollout(
    r: &Rollout,
    settled: &SimWorld,
    nominal: &[ScenarioLabel],
    physics: &PhysicsConfig,
    label: &LabelConfig,
) -> Option<Verdicts<Option<bool>>> {
    let scene = Scene {
        blocks: settled.blocks_at_current_pose(&r.scene.blocks),
        ..r.scene.clone()
    };
    let mut referee = Referee::for_label(&scene, physics, label).ok()?;
    let threshold = label.extraction.threshold_m;
    let mut out = Vec::with_capacity(nominal.len());
    for s in nominal {
        let target = s.target as usize;
        let deleted = referee
            .delete(target, label)
            .map(|d| d.deletion_stable(label));
        let mut pulls = Vec::new();
        if let Some(skill) = &s.skill {
            for d in &skill.directions {
                for o in &d.outcomes {
                    let verdict = if referee.quiet_at(o.mu, label) {
                        referee
                            .extract(target, d.direction, o.mu, label, physics.gravity_mps2)
                            .map(|m| m.max_displacement_m <= threshold)
                    } else {
                        None
                    };
                    pulls.push(verdict);
                }
            }
        }
        out.push((deleted, pulls));
    }
    Some(out)
}

/// Safe and judged counts of one label, per engine.
#[derive(Debug, Clone, Copy, Default)]
struct Tally {
    rapier: (u32, u32),
    mujoco: (u32, u32),
}

impl Tally {
    fn add_rapier(&mut self, safe: bool) {
        self.rapier.0 += u32::from(safe);
        self.rapier.1 += 1;
    }

    fn add_mujoco(&mut self, safe: Option<bool>) {
        if let Some(safe) = safe {
            self.mujoco.0 += u32::from(safe);
            self.mujoco.1 += 1;
        }
    }

    /// The engines' safe fractions averaged, each engine that judged the label weighted
    /// alike (`None` when none did).
    fn p_safe(&self) -> Option<f64> {
        let fractions: Vec<f64> = [self.rapier, self.mujoco]
            .iter()
            .filter(|(_, n)| *n > 0)
            .map(|&(k, n)| f64::from(k) / f64::from(n))
            .collect();
        (!fractions.is_empty()).then(|| fractions.iter().sum::<f64>() / fractions.len() as f64)
    }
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
    let mut deletions = vec![Tally::default(); scenarios.len()];
    let mut pulls: Vec<Vec<Tally>> = scenarios
        .iter()
        .map(|s| vec![Tally::default(); s.skill.as_ref().map_or(0, |k| k.directions.len() * 3)])
        .collect();
    for k in 0..e.rollouts {
        let draws = perturbed(scene, seed, k, e, physics, label.load_share.margin);
        let mut rollout_label = label.clone();
        rollout_label.load_share.margin = draws.margin;
        let Some((verdicts, sim)) = rollout(&draws, &scenarios, physics, &rollout_label) else {
            continue;
        };
        for (i, (deletion, safe)) in verdicts.into_iter().enumerate() {
            deletions[i].add_rapier(deletion);
            for (t, safe) in pulls[i].iter_mut().zip(safe) {
                t.add_rapier(safe);
            }
        }
        if k >= e.mujoco_rollouts {
            continue;
        }
        let Some(verdicts) = mujoco_rollout(&draws, &sim, &scenarios, physics, label) else {
            continue;
        };
        for (i, (deletion, safe)) in verdicts.into_iter().enumerate() {
            deletions[i].add_mujoco(deletion);
            for (t, safe) in pulls[i].iter_mut().zip(safe) {
                t.add_mujoco(safe);
            }
        }
    }
    for (i, s) in scenarios.iter_mut().enumerate() {
        if let Some(p) = deletions[i].p_safe() {
            s.agnostic.p_safe = Some(p);
            s.agnostic.borderline |= EnsembleConfig::split(p);
        }
        if let Some(skill) = s.skill.as_mut() {
            let outcomes = skill
                .directions
                .iter_mut()
                .flat_map(|d| d.outcomes.iter_mut());
            for (o, t) in outcomes.zip(&pulls[i]) {
                if let Some(p) = t.p_safe() {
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
