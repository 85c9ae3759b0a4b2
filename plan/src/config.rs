//! Every physics and labelling setting with its default, in one place; each says why, and the
//! doc section that holds the measurement behind it (docs/labels.md defines the labels,
//! docs/physics.md holds the measurements).

use serde::{Deserialize, Serialize};

use crate::error::{PlanError, Result};

mod ensemble;
mod label;
mod physics;
mod speed;
#[cfg(test)]
mod tests;

pub use ensemble::{EnsembleConfig, DEFAULT_ROLLOUTS, MAX_ROLLOUTS, P_SAFE_BORDERLINE};
pub use label::{
    default_load_share_margin, DeletionConfig, ExtractionConfig, LabelConfig, LoadShareConfig,
    RefereeConfig, DEFAULT_LOAD_SHARE_MARGIN, DEFAULT_MIN_DRAG_WORK_M, DELETION_REST_SCALE,
    DELETION_STEP_S, LOAD_SHARE_BAND, LOAD_SHARE_HOLD_S,
};
pub use physics::{PhysicsConfig, MAX_WINDOW_S, MIN_DT_S};
pub use speed::SpeedConfig;

/// Which scenarios get skill-specific (directional) labels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SkillMode {
    /// None: deletion labels only.
    #[default]
    Off,
    /// Every scenario of the selected scenes.
    All,
    /// Only scenarios whose deletion label is stable (thesis §4.2.2 trains directions on those).
    AgnosticStable,
}

impl SkillMode {
    /// The name job specs write.
    pub fn as_str(self) -> &'static str {
        match self {
            SkillMode::Off => "off",
            SkillMode::All => "all",
            SkillMode::AgnosticStable => "agnostic_stable",
        }
    }
}

/// The MuJoCo referee's time step (s): with its contact settings a full Jenga tower stays far
/// inside the label thresholds; half the step holds it a little better at twice the steps per
/// simulated second (docs/physics.md "Cross-checking against MuJoCo (the referee)").
pub const REFEREE_TIMESTEP_S: f64 = 0.004;

/// How long the referee lets the Rapier-settled scene rest before any experiment (s): the two
/// engines' contacts sit at slightly different depths.
pub const REFEREE_SETTLE_S: f64 = 0.5;

/// The most scenes per (type, param) the referee cross-checks: far past any useful check, low
/// enough that a spec cannot ask for a job's whole length by mistake.
pub const REFEREE_MAX_SCENES: u32 = 100_000;

pub(crate) fn within(field: &str, v: f64, lo: f64, hi: f64, unit: &str) -> Result<()> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(PlanError::config(
            field,
            format!("expected {lo}..={hi} {unit}, got {v}"),
        ))
    }
}

pub(crate) fn positive(field: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(PlanError::config(
            field,
            format!("expected a positive number, got {v}"),
        ))
    }
}
