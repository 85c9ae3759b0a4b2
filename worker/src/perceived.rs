//! The simulation-based baseline (the thesis' "Simulation-Based PI (Perception)", Tables 5.2,
//! 5.4, 5.5): the farm's own Rapier labeller run on a scene as a perception pipeline would
//! report it. The scene is generated and settled exactly as the labeller does; its settled poses
//! are then perturbed by a [`PerceptionNoise`] model (Gaussian position and orientation errors,
//! blocks the pipeline misses), the perceived scene is settled again (the thesis lets the
//! detected objects "settle down under gravity and reach a static equilibrium", §5.2) and every
//! requested target is labelled on it. With no noise the perceived scene is the settled one, so
//! the labels are the ground truth exactly. Owns [`PerceptionNoise`] and [`label_perceived`].

use farm_schemas::rng::Stream;
use farm_schemas::{Block, SceneId, SkillLabels};

use crate::error::WorkerError;
use crate::physics::{delete_and_measure, settle, SettleOutcome, SimWorld};
use crate::{label::skill_labels, scenes};
use farm_plan::spec::{GenSpec, SceneSource};

/// A perception pipeline's errors, per block.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PerceptionNoise {
    /// Standard deviation of each position coordinate (m).
    pub position_sigma_m: f64,
    /// Standard deviation of the rotation error's angle about a random axis (rad).
    pub orientation_sigma_rad: f64,
    /// Chance that a block other than the target is not detected at all (PERCH "does not detect
    /// an object at all" without enough points, §5.2).
    pub miss_probability: f64,
}

impl PerceptionNoise {
    /// Ground-truth poses.
    pub const EXACT: PerceptionNoise = PerceptionNoise {
        position_sigma_m: 0.0,
        orientation_sigma_rad: 0.0,
        miss_probability: 0.0,
    };

    /// The default model. The thesis gives no error figures for PERCH 2.0; it sets the SEA
    /// contact margin to 0.5 cm "to account for perceptual inaccuracies of PERCH" (§5.2), so
    /// errors of that order: σ 2.5 mm per coordinate (a 5 mm margin is 2σ), 2° of rotation, and
    /// 5 % of blocks missed (it misses occluded blocks; its Jenga poses were bad enough that the
    /// thesis rebuilt those scenes by hand, §4.3).
    pub const DEFAULT: PerceptionNoise = PerceptionNoise {
        position_sigma_m: 0.0025,
        orientation_sigma_rad: 2.0 * std::f64::consts::PI / 180.0,
        miss_probability: 0.05,
    };

    /// The sweep `farm eval` reports: exact, half, the default and twice the default.
    pub fn sweep() -> [PerceptionNoise; 4] {
        let d = Self::DEFAULT;
        let scaled = |k: f64| PerceptionNoise {
            position_sigma_m: d.position_sigma_m * k,
            orientation_sigma_rad: d.orientation_sigma_rad * k,
            miss_probability: d.miss_probability * k,
        };
        [Self::EXACT, scaled(0.5), d, scaled(2.0)]
    }

    /// Whether this is [`Self::EXACT`].
    pub fn is_exact(&self) -> bool {
        *self == Self::EXACT
    }

    /// A short name for tables: `σ 2.50 mm, 2.0°, 5.0 % missed`.
    pub fn name(&self) -> String {
        if self.is_exact() {
            return "true poses".into();
        }
        format!(
            "σ {:.2} mm, {:.1}°, {:.1} % missed",
            self.position_sigma_m * 1e3,
            self.orientation_sigma_rad.to_degrees(),
            self.miss_probability * 100.0
        )
    }
}

/// What the simulator predicts for one target.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    /// Deleting the target leaves the others in place.
    pub stable: bool,
    /// The 5 × 3 extractions, when asked for. `None` also when the perceived scene itself does
    /// not come to rest (it collapses before anything is touched): every extraction is then
    /// predicted unsafe.
    pub skill: Option<SkillLabels>,
}

/// Rotates `q` (w, x, y, z) by `angle` about the unit `axis` (world frame).
fn rotate(q: [f64; 4], axis: [f64; 3], angle: f64) -> [f64; 4] {
    let (s, c) = (angle / 2.0).sin_cos();
    let r = [c, axis[0] * s, axis[1] * s, axis[2] * s];
    let [a1, b1, c1, d1] = r;
    let [a2, b2, c2, d2] = q;
    [
        a1 * a2 - b1 * b2 - c1 * c2 - d1 * d2,
        a1 * b2 + b1 * a2 + c1 * d2 - d1 * c2,
        a1 * c2 - b1 * d2 + c1 * a2 + d1 * b2,
        a1 * d2 + b1 * c2 - c1 * b2 + d1 * a2,
    ]
}

/// The perceived poses: every block moved by the noise model; `missed[k]` says whether block k
/// went undetected (the caller decides what that means for the target).
fn perceive(
    settled: &[Block],
    noise: &PerceptionNoise,
    rng: &mut Stream,
) -> (Vec<Block>, Vec<bool>) {
    let mut missed = Vec::with_capacity(settled.len());
    let blocks = settled
        .iter()
        .map(|b| {
            let mut b = b.clone();
            for p in &mut b.position {
                *p += noise.position_sigma_m * rng.normal();
            }
            // A uniform axis (a unit quaternion's vector part, normalised) and a Gaussian angle.
            let u = rng.unit_quaternion();
            let n = (u[1] * u[1] + u[2] * u[2] + u[3] * u[3]).sqrt().max(1e-12);
            let axis = [u[1] / n, u[2] / n, u[3] / n];
            b.quaternion = rotate(
                b.quaternion,
                axis,
                noise.orientation_sigma_rad * rng.normal(),
            );
            // Nothing perceived below the table: a block pushed into it is lifted back onto it.
            b.position[2] =
                b.position[2].max(b.size.iter().copied().fold(f64::INFINITY, f64::min) / 2.0);
            missed.push(rng.uniform() < noise.miss_probability);
            b
        })
        .collect();
    (blocks, missed)
}

/// Labels `targets` of scene `id` of `spec` as a simulator fed perceived poses would: per
/// target a [`Prediction`], with the 5 × 3 extractions when `skill`. The noise draws are
/// seeded by `seed` and the scene, so a rerun gives the same predictions.
pub fn label_perceived(
    spec: &GenSpec,
    id: SceneId,
    targets: &[u32],
    noise: &PerceptionNoise,
    skill: bool,
    seed: u64,
) -> crate::Result<Vec<Prediction>> {
    let key = spec
        .scenes()
        .into_iter()
        .find_map(|s| match s {
            SceneSource::Generated(i, k) if i == id => Some(k),
            _ => None,
        })
        .ok_or_else(|| WorkerError::Baseline {
            scene: id.0,
            message: "not one of the job's generated scenes".into(),
        })?;
    let rejected = |r: farm_schemas::RejectReason| WorkerError::Baseline {
        scene: id.0,
        message: format!("the labeller rejects it ({r:?})"),
    };
    let scene =
        scenes::generate(spec.seed, id, key, &spec.noise, &spec.physics).map_err(rejected)?;
    if let Some(&target) = targets.iter().find(|&&t| t as usize >= scene.blocks.len()) {
        return Err(WorkerError::Baseline {
            scene: id.0,
            message: format!(
                "target {target} of {} blocks; the dataset does not match its job spec",
                scene.blocks.len()
            ),
        });
    }
    let (physics, label) = (&spec.physics, &spec.label);
    let mut sim = SimWorld::build(&scene, physics);
    if let SettleOutcome::Rejected(r) = settle(&mut sim, physics) {
        return Err(rejected(r));
    }
    let predict = |world: &SimWorld, t: usize| -> Prediction {
        let stable = delete_and_measure(world, t, physics, label).is_some_and(|a| a.stable);
        let skill = if skill {
            skill_labels(world, t, physics, label)
        } else {
            None
        };
        Prediction { stable, skill }
    };
    if noise.is_exact() {
        // The labeller's own settled world: the ground truth by construction.
        return Ok(targets.iter().map(|&t| predict(&sim, t as usize)).collect());
    }
    let settled = sim.blocks_at_current_pose(&scene.blocks);
    let mut rng = Stream::from_words(&[seed, id.0, 0x7065_7263_6569_7665]); // "perceive"
    let (perceived, missed) = perceive(&settled, noise, &mut rng);
    // One perceived world per set of detected blocks: the target is always detected (its mask is
    // given), so a target that was missed gets a world of its own with it put back.
    // The perceived scene may settle anywhere: the drift limit that rejects generated scenes does
    // not apply (a block perceived 3 mm too high simply drops); one that does not come to rest
    // in the labeller's time limit, or blows up, has collapsed.
    let resettle = farm_plan::config::PhysicsConfig {
        settle_max_drift_m: f64::INFINITY,
        ..physics.clone()
    };
    let world_for = |keep: &dyn Fn(usize) -> bool| -> Option<(SimWorld, Vec<usize>)> {
        let index: Vec<usize> = (0..perceived.len()).filter(|&k| keep(k)).collect();
        let s = farm_schemas::Scene {
            blocks: index.iter().map(|&k| perceived[k].clone()).collect(),
            ..scene.clone()
        };
        let mut w = SimWorld::build(&s, &resettle);
        matches!(settle(&mut w, &resettle), SettleOutcome::Settled { .. }).then_some((w, index))
    };
    let collapsed = Prediction {
        stable: false,
        skill: None,
    };
    let shared = world_for(&|k| !missed[k]);
    Ok(targets
        .iter()
        .map(|&t| {
            let t = t as usize;
            let own;
            let world = if missed.get(t).copied().unwrap_or(false) {
                own = world_for(&|k| !missed[k] || k == t);
                own.as_ref()
            } else {
                shared.as_ref()
            };
            match world {
                Some((w, index)) => match index.iter().position(|&k| k == t) {
                    Some(i) => predict(w, i),
                    None => collapsed.clone(),
                },
                None => collapsed.clone(),
            }
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perceived_poses_follow_the_noise_model() {
        let block = Block {
            size: farm_schemas::JENGA_BLOCK_SIZE,
            position: [0.0, 0.0, 0.5],
            quaternion: [1.0, 0.0, 0.0, 0.0],
            mass: None,
            friction: None,
        };
        let blocks = vec![block; 4000];
        let noise = PerceptionNoise::DEFAULT;
        let (out, missed) = perceive(&blocks, &noise, &mut Stream::from_words(&[7]));
        let n = out.len() as f64;
        for k in 0..3 {
            let var = out
                .iter()
                .map(|b| (b.position[k] - blocks[0].position[k]).powi(2))
                .sum::<f64>()
                / n;
            let sd = var.sqrt();
            assert!(
                (sd / noise.position_sigma_m - 1.0).abs() < 0.05,
                "axis {k}: σ {sd}"
            );
        }
        // The rotation angle of each block: |N(0, σ)|, whose mean is σ √(2/π).
        let mean_angle = out
            .iter()
            .map(|b| 2.0 * b.quaternion[0].abs().min(1.0).acos())
            .sum::<f64>()
            / n;
        let expect = noise.orientation_sigma_rad * (2.0 / std::f64::consts::PI).sqrt();
        assert!(
            (mean_angle / expect - 1.0).abs() < 0.05,
            "{mean_angle} vs {expect}"
        );
        let frac = missed.iter().filter(|&&m| m).count() as f64 / n;
        assert!((frac - noise.miss_probability).abs() < 0.01, "{frac}");
        // Exact perception moves nothing and misses nothing.
        let (same, none) = perceive(
            &blocks[..10],
            &PerceptionNoise::EXACT,
            &mut Stream::from_words(&[7]),
        );
        assert_eq!(same, blocks[..10].to_vec());
        assert!(none.iter().all(|m| !m));
    }

    #[test]
    fn the_sweep_names_each_level() {
        let names: Vec<String> = PerceptionNoise::sweep().iter().map(|n| n.name()).collect();
        assert_eq!(
            names,
            [
                "true poses",
                "σ 1.25 mm, 1.0°, 2.5 % missed",
                "σ 2.50 mm, 2.0°, 5.0 % missed",
                "σ 5.00 mm, 4.0°, 10.0 % missed"
            ]
        );
    }
}
