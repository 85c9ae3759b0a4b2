//! The label ensemble behind `p_safe` (docs/labels.md "P(safe)"): what each rollout perturbs, and
//! its bounds.

use serde::{Deserialize, Serialize};

use super::*;

/// What a camera does not see, drawn K times per scene: each rollout is the scene with every
/// block perturbed within these sizes, re-settled and labelled as the nominal one is; a label's
/// `p_safe` is the fraction of the rollouts that settled in which it is safe. Rapier has one
/// Coulomb coefficient per contact, so static and kinetic friction are not told apart: the
/// per-block spread covers both.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EnsembleConfig {
    /// Rollouts per scene (0 = off). Without the table the ensemble is off; a table that does
    /// not name it gets [`DEFAULT_ROLLOUTS`].
    #[serde(default = "default_rollouts")]
    pub rollouts: u32,
    /// Each block's extent along each axis is cut by up to this (m), never grown, so a
    /// perturbed block cannot overlap the neighbours it was generated against: sawn wooden
    /// blocks vary by a few tenths of a millimetre, which is what decides how a resting block's
    /// weight splits among its supports.
    pub extent_tolerance_m: f64,
    /// Each block's friction is scaled by a factor in [1 − spread, 1 + spread]: wood's friction
    /// varies by this much from block to block and from face to face.
    pub friction_spread: f64,
    /// Each block is moved horizontally by up to this (m), within the room its cut extents
    /// leave: placement a camera cannot resolve.
    pub pose_offset_m: f64,
}

impl Default for EnsembleConfig {
    fn default() -> Self {
        EnsembleConfig {
            rollouts: 0,
            extent_tolerance_m: 0.0003,
            friction_spread: 0.15,
            pose_offset_m: 0.0002,
        }
    }
}

/// Most rollouts per scene a spec may ask for: each is a whole labelling of the scene.
pub const MAX_ROLLOUTS: u32 = 64;

/// Rollouts per scene when `[labels.ensemble]` names none: `p_safe` in eighths, at a cost
/// within the ensemble's budget of 4× the nominal labelling (what it costs: docs/benchmarks.md
/// "The label ensemble").
pub const DEFAULT_ROLLOUTS: u32 = 8;

fn default_rollouts() -> u32 {
    DEFAULT_ROLLOUTS
}

/// With the ensemble on, a label is borderline when its rollouts split: `p_safe` strictly
/// between this and 1 − this (docs/labels.md "P(safe)").
pub const P_SAFE_BORDERLINE: f64 = 0.1;

impl EnsembleConfig {
    /// True when no ensemble runs.
    pub fn is_off(&self) -> bool {
        self.rollouts == 0
    }

    /// Checks every field; errors name the field.
    pub fn validate(&self) -> Result<()> {
        if self.rollouts > MAX_ROLLOUTS {
            return Err(PlanError::config(
                "label.ensemble.rollouts",
                format!(
                    "expected 0..={MAX_ROLLOUTS} rollouts per scene, got {}",
                    self.rollouts
                ),
            ));
        }
        within(
            "label.ensemble.extent_tolerance_m",
            self.extent_tolerance_m,
            0.0,
            0.002,
            "m",
        )?;
        within(
            "label.ensemble.friction_spread",
            self.friction_spread,
            0.0,
            0.5,
            "(relative)",
        )?;
        within(
            "label.ensemble.pose_offset_m",
            self.pose_offset_m,
            0.0,
            0.001,
            "m",
        )?;
        Ok(())
    }

    /// Whether a `p_safe` counts as borderline ([`P_SAFE_BORDERLINE`]).
    pub fn split(p_safe: f64) -> bool {
        p_safe > P_SAFE_BORDERLINE && p_safe < 1.0 - P_SAFE_BORDERLINE
    }
}
