//! P(safe): how sure a label is, from perturbed rollouts (`LabelConfig::ensemble`; docs/labels.md
//! "P(safe)"). Each rollout is the scene as generated with what a camera cannot see drawn
//! anew — every block's extents cut by up to the tolerance, its friction scaled, its position
//! offset within the room the cut leaves — and the load split a solver gives the held target
//! drawn too (the load-share rule's margin), re-settled and judged as the nominal scene is
//! (deletion, and the 5 × 3 pulls where the nominal scenario has them), each experiment run
//! only until its verdict is decided (`physics::Until::Verdict`); the first
//! `mujoco_rollouts` are judged in MuJoCo too (the referee, from the poses Rapier settled
//! them to). After the first `screen_rollouts`, a label they all judged as its nominal verdict
//! (and not borderline, nor a share the margin draw can flip) is judged no more. A label's
//! `p_safe` is the fraction of the settled rollouts that judged it in which it is safe, per
//! engine, the engines' fractions averaged. The draws come from the scene's own random stream
//! (job seed, scene key, rollout), so `p_safe` does not depend on threads or workers; the
//! nominal labels are untouched, except that a label whose rollouts split is borderline.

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
/// friction-minor order (empty where the nominal scenario has none); `None` where the label
/// was not judged (the screen settled it, or MuJoCo could not judge it).
type Verdicts = Vec<(Option<bool>, Vec<Option<bool>>)>;

/// The labels a rollout judges, per scenario: its deletion and each of its pulls.
#[derive(Debug, Clone, PartialEq)]
struct Wanted {
    deletion: bool,
    pulls: Vec<bool>,
}

impl Wanted {
    fn any(&self) -> bool {
        self.deletion || self.pulls.iter().any(|&w| w)
    }
}

/// One rollout judged in Rapier, and the world it settled to (`None` when it did not settle
/// or a simulation blew up).
fn rollout(
    r: &Rollout,
    nominal: &[ScenarioLabel],
    wanted: &[Wanted],
    physics: &PhysicsConfig,
    label: &LabelConfig,
) -> Option<(Verdicts, SimWorld)> {
    let mut sim = SimWorld::build(&r.scene, physics);
    sim.set_friction_scales(r.friction_scales.clone());
    match settle(&mut sim, physics) {
        SettleOutcome::Settled { .. } => {}
        SettleOutcome::Rejected(_) => return None,
    }
    let mut out = Vec::with_capacity(nominal.len());
    for (s, w) in nominal.iter().zip(wanted) {
        let target = s.target as usize;
        let deleted = if w.deletion {
            Some(deletion(&sim, target, physics, label, Until::Verdict)?.stable)
        } else {
            None
        };
        let pulls = match &s.skill {
            Some(_) if w.pulls.iter().any(|&p| p) => {
                skill_verdicts(&sim, target, physics, label, &w.pulls)?
            }
            _ => vec![None; w.pulls.len()],
        };
        out.push((deleted, pulls));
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
    wanted: &[Wanted],
    physics: &PhysicsConfig,
    label: &LabelConfig,
) -> Option<Verdicts> {
    let scene = Scene {
        blocks: settled.blocks_at_current_pose(&r.scene.blocks),
        ..r.scene.clone()
    };
    let mut referee = Referee::for_label(&scene, physics, label).ok()?;
    let threshold = label.extraction.threshold_m;
    let mut out = Vec::with_capacity(nominal.len());
    for (s, w) in nominal.iter().zip(wanted) {
        let target = s.target as usize;
        let deleted = w
            .deletion
            .then(|| referee.delete(target, label))
            .flatten()
            .map(|d| d.deletion_stable(label));
        let mut pulls = Vec::new();
        if let Some(skill) = &s.skill {
            let outcomes = skill
                .directions
                .iter()
                .flat_map(|d| d.outcomes.iter().map(move |o| (d.direction, o.mu)));
            for ((direction, mu), &w) in outcomes.zip(&w.pulls) {
                let verdict = if w && referee.quiet_at(mu, label) {
                    referee
                        .extract(target, direction, mu, label, physics.gravity_mps2)
                        .map(|m| m.max_displacement_m <= threshold)
                } else {
                    None
                };
                pulls.push(verdict);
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
    fn add(&mut self, rapier: Option<bool>, mujoco: Option<bool>) {
        for (count, safe) in [(&mut self.rapier, rapier), (&mut self.mujoco, mujoco)] {
            if let Some(safe) = safe {
                count.0 += u32::from(safe);
                count.1 += 1;
            }
        }
    }

    /// Whether the rollouts so far judged the label, and every one as `nominal` (the screen:
    /// `EnsembleConfig::screen_rollouts`).
    fn settled_as(&self, nominal: bool) -> bool {
        let agree = |(k, n): (u32, u32)| k == if nominal { n } else { 0 };
        self.rapier.1 > 0 && agree(self.rapier) && agree(self.mujoco)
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

/// A nominal scenario's pulls in direction-major, friction-minor order: each one's verdict and
/// whether the screen must let it through (borderline, or a share the margin draw can flip).
fn nominal_pulls<'a>(
    s: &'a ScenarioLabel,
    label: &'a LabelConfig,
) -> impl Iterator<Item = (bool, bool)> + 'a {
    let e = &label.ensemble;
    s.skill
        .iter()
        .flat_map(|k| k.directions.iter().flat_map(|d| d.outcomes.iter()))
        .map(|o| {
            let flips = o
                .load_share
                .is_some_and(|share| e.margin_can_flip(label.load_share.margin, share));
            (o.safe, o.borderline || flips)
        })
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
        .map(|s| vec![Tally::default(); nominal_pulls(s, label).count()])
        .collect();
    let mut wanted: Vec<Wanted> = pulls
        .iter()
        .map(|p| Wanted {
            deletion: true,
            pulls: vec![true; p.len()],
        })
        .collect();
    for k in 0..e.rollouts {
        if e.screen_ends_at(k) {
            for (i, s) in scenarios.iter().enumerate() {
                let a = &s.agnostic;
                wanted[i].deletion = a.borderline || !deletions[i].settled_as(a.stable);
                for ((w, t), (safe, through)) in wanted[i]
                    .pulls
                    .iter_mut()
                    .zip(&pulls[i])
                    .zip(nominal_pulls(s, label))
                {
                    *w = through || !t.settled_as(safe);
                }
            }
            if !wanted.iter().any(Wanted::any) {
                break;
            }
        }
        let draws = perturbed(scene, seed, k, e, physics, label.load_share.margin);
        let mut rollout_label = label.clone();
        rollout_label.load_share.margin = draws.margin;
        let Some((verdicts, sim)) = rollout(&draws, &scenarios, &wanted, physics, &rollout_label)
        else {
            continue;
        };
        let mujoco = (k < e.mujoco_rollouts)
            .then(|| mujoco_rollout(&draws, &sim, &scenarios, &wanted, physics, label))
            .flatten();
        for (i, (deletion, safe)) in verdicts.into_iter().enumerate() {
            let m = mujoco.as_ref().and_then(|m| m.get(i));
            deletions[i].add(deletion, m.and_then(|m| m.0));
            for (j, (t, safe)) in pulls[i].iter_mut().zip(safe).enumerate() {
                t.add(safe, m.and_then(|m| m.1.get(j).copied().flatten()));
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
