//! Skill-specific labels: pull the target 0.2 m in one direction and see what else moves
//! (thesis §3.2, §4.1.2).

use rapier3d::prelude::*;

use farm_schemas::{Direction, ExtractionModel};

use super::settle::{max_speeds, max_speeds_except};
use super::shortcut::{RestWatch, Until};
use super::world::{max_corner_distance, SimWorld};
use farm_plan::config::{LabelConfig, PhysicsConfig, LOAD_SHARE_HOLD_S};

/// Angular damping (1/s) of the pulled block: a compliant wrist. The block must be able to tilt
/// by micro-radians so loads on it equalise (a rotation-locked target drags the layer above),
/// but not swing or tumble once it slides off its support. Chosen where less damping let the
/// target drag the layer above and more changed nothing, with contact recycling on
/// (`PhysicsConfig::contact_recycling`); not re-tuned since (docs/physics.md "Extraction models").
pub const TARGET_ANGULAR_DAMPING: f32 = 100.0;

/// What one extraction did to the other blocks.
#[derive(Debug, Clone, PartialEq)]
pub struct ExtractionMeasure {
    /// Largest final corner displacement of any other block (m).
    pub max_displacement_m: f64,
    /// Blocks displaced beyond the threshold.
    pub effect: Vec<u32>,
}

/// The single joint axis that drives the target: the world axis of the pull.
fn motion_axis(direction: Direction) -> JointAxesMask {
    match direction {
        Direction::Up => JointAxesMask::LIN_Z,
        Direction::Fw | Direction::Bk => JointAxesMask::LIN_Y,
        Direction::Lf | Direction::Rt => JointAxesMask::LIN_X,
    }
}

/// Moves `target` along `direction` under friction `mu` on a fork of the settled world, as
/// `label.extraction` says ([`ExtractionModel`]):
///
/// - `gripper`: the target stays a dynamic body tied to a collider-less kinematic "hand" that
///   follows x(t) = ½at² by a joint that locks only the motion axis: along the pull the robot is
///   unstoppable (a pinned block lifts the tower above it), across it the block keeps its natural
///   share of the load, and its spin is damped ([`TARGET_ANGULAR_DAMPING`]). While it touches
///   anything it feels gravity, so it sits at its natural height; once it touches nothing its
///   gravity is cancelled and its off-axis velocity zeroed, so a block pulled off a tower does
///   not fall back onto it ("cancelling out all forces", thesis §3.2).
/// - `pull`: the same joint, and nothing else: no extra damping, gravity always on. A block
///   whose centre passes the edge of its support tips, as a block pulled by a string would.
/// - `kinematic`: the target itself becomes a kinematic body following x(t), rotation fixed:
///   infinite mass in the contact solve, as a V-REP script setting a shape's position.
///
/// Known limit of `gripper`: a lightly loaded layer — only the top layer above the pulled
/// block — is dragged along, in MuJoCo too (docs/physics.md "Skill-specific (extraction)").
///
/// Returns `None` if the simulation blew up.
pub fn extract_and_measure(
    settled: &SimWorld,
    target: usize,
    direction: Direction,
    mu: f64,
    physics: &PhysicsConfig,
    label: &LabelConfig,
) -> Option<ExtractionMeasure> {
    extract_to_end(settled, target, direction, mu, physics, label).map(|(m, _)| m)
}

/// [`extract_and_measure`] with the target's contacts at `mu_target` and every other contact
/// at `mu_rest` (the friction-skew check, `LabelConfig::friction_skew`).
pub fn extract_skewed(
    settled: &SimWorld,
    target: usize,
    direction: Direction,
    (mu_target, mu_rest): (f64, f64),
    physics: &PhysicsConfig,
    label: &LabelConfig,
) -> Option<ExtractionMeasure> {
    let mut sim = settled.fork();
    sim.set_target_friction(target, mu_target, mu_rest);
    extract_in(sim, target, direction, physics, label, Until::End).map(|(m, _)| m)
}

/// [`extract_and_measure`], also returning the world at the end of the extraction (to show
/// what moved: `examples/referee_pictures.rs`).
pub fn extract_to_end(
    settled: &SimWorld,
    target: usize,
    direction: Direction,
    mu: f64,
    physics: &PhysicsConfig,
    label: &LabelConfig,
) -> Option<(ExtractionMeasure, SimWorld)> {
    extract_at(settled, target, direction, mu, physics, label, Until::End)
}

/// Whether a pull of `target` along `direction` at friction `mu` is safe, run only until that
/// is decided (an ensemble rollout): a sideways pull is unsafe once another block's centre has
/// moved by more than [`decided_m`]; otherwise run to the end (or rest, with `label.speed`) and judged as the
/// nominal pull is. `None` if the simulation blew up.
pub(crate) fn extraction_verdict(
    settled: &SimWorld,
    target: usize,
    direction: Direction,
    mu: f64,
    physics: &PhysicsConfig,
    label: &LabelConfig,
) -> Option<bool> {
    extract_at(
        settled,
        target,
        direction,
        mu,
        physics,
        label,
        Until::Verdict,
    )
    .map(|(m, _)| m.effect.is_empty())
}

/// A pull on a fork of `settled` with every contact at friction `mu`.
fn extract_at(
    settled: &SimWorld,
    target: usize,
    direction: Direction,
    mu: f64,
    physics: &PhysicsConfig,
    label: &LabelConfig,
    until: Until,
) -> Option<(ExtractionMeasure, SimWorld)> {
    let mut sim = settled.fork();
    sim.set_friction(mu);
    extract_in(sim, target, direction, physics, label, until)
}

/// The blocks resting on `target` (centre above the target's, touching it) and the share of
/// each one's support that the target carries, after it has been held still at friction `mu`
/// as the `kinematic` model holds it, for [`LOAD_SHARE_HOLD_S`]: the quantity the load-share
/// rule judges (`LabelConfig::load_share_margin`, `examples/load_share.rs`).
pub fn held_load_shares(
    settled: &SimWorld,
    target: usize,
    mu: f64,
    physics: &PhysicsConfig,
) -> Vec<(u32, f64)> {
    let mut sim = settled.fork();
    sim.set_friction(mu);
    sim.hold(target);
    // A settle may end with the blocks asleep, and a sleeping block's contacts keep their
    // last solve.
    sim.world.wake_up_all(true);
    for _ in 0..physics.steps_for(LOAD_SHARE_HOLD_S) {
        sim.step();
    }
    let z = |i: usize| sim.pose(i).translation.z;
    (0..sim.len())
        .filter(|&j| j != target && sim.has(j) && z(j) > z(target))
        .filter_map(|j| {
            let share = sim.support_share(j, target);
            (share > 0.0).then_some((j as u32, share))
        })
        .collect()
}

/// How far (m) another block's centre must have moved for a pull to be decided unsafe before
/// its end: the threshold times `borderline_ratio` squared (20 mm by default), twice past the
/// band. A centre, not a corner: a tall block a pull rocks swings its corners by more than
/// that and comes back (the smoke preset's towers, `worker/tests/speed.rs`).
pub fn decided_m(label: &LabelConfig) -> f64 {
    label.extraction.threshold_m * label.borderline_ratio * label.borderline_ratio
}

/// The extraction itself, on a fork whose frictions are already set. It stops at rest
/// (`label.speed.rest_stop`) and, for a rollout or with `label.speed.stop_when_decided`, once a
/// block is displaced beyond the band.
fn extract_in(
    mut sim: SimWorld,
    target: usize,
    direction: Direction,
    physics: &PhysicsConfig,
    label: &LabelConfig,
    until: Until,
) -> Option<(ExtractionMeasure, SimWorld)> {
    debug_assert!(target < sim.len());
    let model = label.extraction.model;
    let others: Vec<usize> = (0..sim.len())
        .filter(|&i| i != target && sim.has(i))
        .collect();
    let start: Vec<_> = others.iter().map(|&i| sim.corners(i)).collect();
    let centres: Vec<_> = others.iter().map(|&i| sim.pose(i).translation).collect();
    let mut watch = RestWatch::new(physics, label.speed.rest_stop);
    let decided = decided_m(label) as f32;

    let handle = sim.bodies[target];
    let p0 = sim.pose(target);
    let collider = sim.world.bodies[handle].colliders().first().copied();
    // The body the trajectory drives: a hand tied to the target, or the target itself.
    let driven = match model {
        ExtractionModel::Kinematic => {
            sim.hold(target);
            handle
        }
        ExtractionModel::Gripper | ExtractionModel::Pull => {
            if model == ExtractionModel::Gripper {
                sim.world.bodies[handle].set_angular_damping(TARGET_ANGULAR_DAMPING);
            }
            // The hand has no rotation, so the joint frame is the world's axes; the target's
            // frame is given relative to its own rotation so the two coincide at the start.
            let hand = sim.world.insert_body(
                RigidBodyBuilder::kinematic_position_based()
                    .pose(Pose::from_translation(p0.translation)),
            );
            let joint = GenericJointBuilder::new(motion_axis(direction))
                .local_frame2(Pose::from_rotation(p0.rotation.inverse()));
            sim.world.insert_impulse_joint(hand, handle, joint);
            hand
        }
    };
    sim.world.wake_up_all(true);

    let [dx, dy, dz] = direction.unit();
    let dir = Vector::new(dx as f32, dy as f32, dz as f32);
    let dt = physics.dt_s;
    let steps = physics.steps_for(label.extraction_duration_s());
    let mut floating = false;
    for k in 1..=steps {
        let t = k as f64 * dt;
        let s = (0.5 * label.extraction.accel_mps2 * t * t).min(label.extraction.distance_m);
        if let Some(b) = sim.world.bodies.get_mut(driven) {
            b.set_next_kinematic_translation(p0.translation + dir * s as f32);
        }
        sim.step();
        let (lin, _) = max_speeds(&sim)?;
        if lin > physics.blow_up_speed_mps {
            return None;
        }
        // Not a lift: a block the target carries up can fall back where it was (the thesis
        // preset's Jenga, docs/labels.md "Speed").
        if direction != Direction::Up
            && (until == Until::Verdict || label.speed.stop_when_decided)
            && others
                .iter()
                .zip(&centres)
                .any(|(&i, c)| sim.pose(i).translation.distance(*c) > decided)
        {
            break;
        }
        // The drive is over once the target touches no block (the table moves nothing) and
        // the rest of its straight path meets none; a `pull` target falls where it will, so its drive never is.
        // Asked only while the others are calm: the contact and path checks cost a scan.
        let drive_over = || {
            model != ExtractionModel::Pull
                && sim.touching(target).is_empty()
                && sim.path_clear(target, dir, (label.extraction.distance_m - s) as f32)
        };
        if watch.at_rest(max_speeds_except(&sim, Some(target))?, drive_over) {
            break;
        }
        if model == ExtractionModel::Gripper && !floating && k > 1 {
            let touching = collider.is_some_and(|c| {
                sim.world
                    .contact_pairs_with(c)
                    .any(|p| p.has_any_active_contact())
            });
            if !touching {
                floating = true;
                let body = &mut sim.world.bodies[handle];
                body.set_gravity_scale(0.0, true);
                let v = body.linvel();
                body.set_linvel(dir * v.dot(dir), true);
            }
        }
    }
    let mut max_displacement_m = 0.0f64;
    let mut effect = Vec::new();
    for (k, &i) in others.iter().enumerate() {
        let d = max_corner_distance(&start[k], &sim.corners(i));
        max_displacement_m = max_displacement_m.max(d);
        if d > label.extraction.threshold_m {
            effect.push(i as u32);
        }
    }
    Some((
        ExtractionMeasure {
            max_displacement_m,
            effect,
        },
        sim,
    ))
}
