//! Settling: let a freshly built scene come to rest once, and reject it if it will not.

use farm_schemas::RejectReason;

use super::world::{max_corner_distance, SimWorld};
use farm_plan::config::PhysicsConfig;

/// Result of settling a scene.
#[derive(Debug, Clone, PartialEq)]
pub enum SettleOutcome {
    /// At rest; the world now holds the settled state.
    Settled {
        /// Steps simulated.
        steps: usize,
        /// Largest corner displacement from the generated pose (m).
        drift_m: f64,
    },
    /// Not usable as a scene.
    Rejected(RejectReason),
}

/// Largest linear and angular speed over the present blocks; `None` on non-finite state.
pub(crate) fn max_speeds(sim: &SimWorld) -> Option<(f64, f64)> {
    max_speeds_except(sim, None)
}

/// [`max_speeds`] over every present block but `skip`.
pub(crate) fn max_speeds_except(sim: &SimWorld, skip: Option<usize>) -> Option<(f64, f64)> {
    let mut lin = 0.0f64;
    let mut ang = 0.0f64;
    for i in 0..sim.len() {
        if !sim.has(i) || Some(i) == skip {
            continue;
        }
        let v = f64::from(sim.linvel(i).length());
        let w = f64::from(sim.angvel(i).length());
        let t = sim.pose(i).translation;
        if !v.is_finite() || !w.is_finite() || !t.is_finite() {
            return None;
        }
        lin = lin.max(v);
        ang = ang.max(w);
    }
    Some((lin, ang))
}

/// Whether every present block sleeps.
fn all_asleep(sim: &SimWorld) -> bool {
    (0..sim.len()).all(|i| !sim.has(i) || sim.sleeping(i))
}

/// Steps `sim` until it is at rest (design §4: speeds < 1e-3 m/s and spins < 1e-2 rad/s for a
/// window, or all asleep), or rejects it.
pub fn settle(sim: &mut SimWorld, cfg: &PhysicsConfig) -> SettleOutcome {
    let start = sim.all_corners();
    let min_steps = cfg.steps_for(cfg.settle_min_s);
    let max_steps = cfg.steps_for(cfg.settle_max_s).max(min_steps);
    let window = cfg.steps_for(cfg.settle_window_s);
    let mut calm = 0usize;
    let mut last = (0.0, 0.0);
    for step in 1..=max_steps {
        sim.step();
        let Some((lin, ang)) = max_speeds(sim) else {
            return SettleOutcome::Rejected(RejectReason::PhysicsBlowUp);
        };
        if lin > cfg.blow_up_speed_mps {
            return SettleOutcome::Rejected(RejectReason::PhysicsBlowUp);
        }
        last = (lin, ang);
        if lin < cfg.settle_speed_mps && ang < cfg.settle_spin_radps {
            calm += 1;
        } else {
            calm = 0;
        }
        if step >= min_steps && (calm >= window || all_asleep(sim)) {
            let drift_m = start
                .iter()
                .enumerate()
                .filter_map(|(i, c)| c.as_ref().map(|c| max_corner_distance(c, &sim.corners(i))))
                .fold(0.0, f64::max);
            if drift_m > cfg.settle_max_drift_m {
                return SettleOutcome::Rejected(RejectReason::Drifted {
                    max_drift_m: drift_m,
                });
            }
            return SettleOutcome::Settled {
                steps: step,
                drift_m,
            };
        }
    }
    SettleOutcome::Rejected(RejectReason::NotSettled {
        max_speed_mps: last.0,
        max_spin_radps: last.1,
    })
}
