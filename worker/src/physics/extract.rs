//! Skill-specific labels: pull the target 0.2 m in one direction and see what else moves
//! (thesis §3.2, §4.1.2).

use rapier3d::prelude::*;

use farm_schemas::Direction;

use super::settle::max_speeds;
use super::world::{max_corner_distance, SimWorld};
use crate::config::{LabelConfig, PhysicsConfig};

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

/// Moves `target` along `direction` under friction `mu` on a fork of the settled world.
///
/// The target stays dynamic, with gravity cancelled ("cancelling out all forces", thesis §3.2),
/// and is tied to a collider-less kinematic "hand" that follows x(t) = ½at² by a joint that
/// locks only the motion axis: along the pull the robot is unstoppable (a pinned block lifts
/// the tower above it), across it the block keeps its natural share of the load. Measured on a
/// full 8-layer tower at medium friction (docs/physics.md): locking all six axes (or using a
/// kinematic target) makes the target act as infinite mass in the contact solve and drags the
/// whole tower above a bottom-middle block 26–36 mm when it is pulled along its long axis; with
/// the single-axis joint the rest moves 0.12 mm. A velocity-reset target without a joint was
/// tried too: it cannot lift what sits on it (0.5 mm of travel under seven layers).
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
    debug_assert!(target < settled.len());
    let mut sim = settled.fork();
    sim.set_friction(mu);
    let others: Vec<usize> = (0..sim.len())
        .filter(|&i| i != target && sim.has(i))
        .collect();
    let start: Vec<_> = others.iter().map(|&i| sim.corners(i)).collect();

    let handle = sim.bodies[target];
    let p0 = sim.pose(target);
    sim.world.bodies[handle].set_gravity_scale(0.0, true);
    // The hand has no rotation, so the joint frame is the world's axes; the target's frame is
    // given relative to its own rotation so the two coincide at the start.
    let hand = sim.world.insert_body(
        RigidBodyBuilder::kinematic_position_based().pose(Pose::from_translation(p0.translation)),
    );
    let joint = GenericJointBuilder::new(motion_axis(direction))
        .local_frame2(Pose::from_rotation(p0.rotation.inverse()));
    sim.world.insert_impulse_joint(hand, handle, joint);
    sim.world.wake_up_all(true);

    let [dx, dy, dz] = direction.unit();
    let dir = Vector::new(dx as f32, dy as f32, dz as f32);
    let dt = physics.dt_s;
    let steps = physics.steps_for(label.extraction_duration_s());
    for k in 1..=steps {
        let t = k as f64 * dt;
        let s = (0.5 * label.extraction_accel_mps2 * t * t).min(label.extraction_distance_m);
        if let Some(b) = sim.world.bodies.get_mut(hand) {
            b.set_next_kinematic_translation(p0.translation + dir * s as f32);
        }
        sim.step();
        let (lin, _) = max_speeds(&sim)?;
        if lin > physics.blow_up_speed_mps {
            return None;
        }
    }
    let mut max_displacement_m = 0.0f64;
    let mut effect = Vec::new();
    for (k, &i) in others.iter().enumerate() {
        let d = max_corner_distance(&start[k], &sim.corners(i));
        max_displacement_m = max_displacement_m.max(d);
        if d > label.extraction_threshold_m {
            effect.push(i as u32);
        }
    }
    Some(ExtractionMeasure {
        max_displacement_m,
        effect,
    })
}
