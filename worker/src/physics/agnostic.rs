//! Skill-agnostic labels: delete the target and watch the rest for a short window (thesis §4.1.2).

use farm_schemas::AgnosticLabel;

use super::settle::max_speeds;
use super::shortcut::{Frozen, RestWatch, Until};
use super::world::{max_corner_distance, SimWorld};
use farm_plan::config::{LabelConfig, PhysicsConfig};

/// Deletes `target` from a fork of the settled world and measures, for every other block, the
/// largest corner displacement and the largest velocity change over the window. Peaks, not
/// end-of-window values: a toppled block is often at rest again by 0.25 s. The deletion steps
/// at `label.deletion.step_s` ([`LabelConfig::deletion_physics`]). With `label.speed` the
/// window ends early once everything is at rest again (by `label.deletion.rest_scale` times
/// the settle thresholds), and the blocks the deletion cannot reach are frozen
/// (`crate::physics::shortcut`).
///
/// Returns `None` if the simulation blew up (non-finite or absurd speeds).
pub fn delete_and_measure(
    settled: &SimWorld,
    target: usize,
    physics: &PhysicsConfig,
    label: &LabelConfig,
) -> Option<AgnosticLabel> {
    deletion(settled, target, physics, label, Until::End)
}

/// [`delete_and_measure`], run to the end of the window or (`Until::Verdict`, an ensemble
/// rollout) only until some block passes a threshold: the peaks only grow, so the verdict is
/// then the full window's.
pub(crate) fn deletion(
    settled: &SimWorld,
    target: usize,
    physics: &PhysicsConfig,
    label: &LabelConfig,
    until: Until,
) -> Option<AgnosticLabel> {
    match run(settled, target, physics, label, until, true)? {
        Some(l) => Some(l),
        // Something came near a frozen block: the same deletion with every block free.
        None => run(settled, target, physics, label, until, false)?,
    }
}

/// One deletion; `Some(None)` when a frozen block was approached.
fn run(
    settled: &SimWorld,
    target: usize,
    physics: &PhysicsConfig,
    label: &LabelConfig,
    until: Until,
    freeze: bool,
) -> Option<Option<AgnosticLabel>> {
    debug_assert!(target < settled.len());
    let physics = &label.deletion_physics(physics);
    let mut sim = settled.fork();
    sim.set_step(physics.dt_s);
    let others: Vec<usize> = (0..sim.len())
        .filter(|&i| i != target && sim.has(i))
        .collect();
    let start: Vec<_> = others.iter().map(|&i| sim.corners(i)).collect();
    let v0: Vec<_> = others.iter().map(|&i| sim.linvel(i)).collect();
    let frozen = Frozen::below(&mut sim, target, 1, freeze && label.speed.freeze_unreached);
    sim.remove(target);

    let mut watch = RestWatch::new(physics, label.speed.rest_stop);
    let mut disp = vec![0.0f64; others.len()];
    let mut dv = vec![0.0f64; others.len()];
    for _ in 0..physics.steps_for(label.deletion.duration_s) {
        sim.step();
        let speeds = max_speeds(&sim)?;
        if speeds.0 > physics.blow_up_speed_mps {
            return None;
        }
        let mut disturbed = false;
        for (k, &i) in others.iter().enumerate() {
            disp[k] = disp[k].max(max_corner_distance(&start[k], &sim.corners(i)));
            dv[k] = dv[k].max(f64::from((sim.linvel(i) - v0[k]).length()));
            disturbed |= disp[k] > label.deletion.displacement_threshold_m
                || dv[k] > label.deletion.velocity_threshold_mps;
        }
        if !frozen.is_empty() && frozen.breached(&sim) {
            return Some(None);
        }
        if (until == Until::Verdict && disturbed) || watch.at_rest(speeds, || true) {
            break;
        }
    }
    let effect: Vec<u32> = others
        .iter()
        .enumerate()
        .filter(|&(k, _)| {
            disp[k] > label.deletion.displacement_threshold_m
                || dv[k] > label.deletion.velocity_threshold_mps
        })
        .map(|(_, &i)| i as u32)
        .collect();
    let max_disp = disp.iter().copied().fold(0.0, f64::max);
    let peak_dv = dv.iter().copied().fold(0.0, f64::max);
    let ratio = label.deletion_severity(max_disp, peak_dv);
    Some(Some(AgnosticLabel {
        stable: effect.is_empty(),
        max_corner_displacement_m: max_disp,
        peak_dv_mps: peak_dv,
        effect,
        borderline: label.is_borderline(ratio, 1.0),
        p_safe: None,
    }))
}
