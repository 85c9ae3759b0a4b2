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
    /// Rollouts per scene (0 = off). Every preset has [`DEFAULT_ROLLOUTS`], and so does a
    /// `[labels.ensemble]` table that does not name it.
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
    /// The load split (share): each rollout judges the load-share rule at its own margin,
    /// drawn in [M − spread, M + spread] around the nominal margin M (kept inside
    /// [`MARGIN_FLOOR`, [`MARGIN_CEILING`]]; no effect with the rule off). How a load resting
    /// on three supports splits among them is statically indeterminate and engines settle it
    /// apart, so the margin is what an engine other than Rapier could have asked for
    /// (docs/labels.md "P(safe)").
    pub margin_spread: f64,
    /// A second engine: the first this many rollouts are judged in MuJoCo too (the referee,
    /// by displacement alone), from the poses Rapier settled them to, and a label's `p_safe`
    /// is the two engines' safe fractions averaged. What separates engines — contact
    /// compliance, the friction cone, how a solver splits load — is then sampled by an engine
    /// that has it, not imitated inside Rapier.
    pub mujoco_rollouts: u32,
    /// Screening: a label whose first this many rollouts all agree with its nominal verdict,
    /// which is not borderline and whose share the margin draw cannot flip
    /// ([`EnsembleConfig::margin_can_flip`]), is judged by those alone (`p_safe` 0 or 1); every
    /// other label by all `rollouts` (0, or `rollouts` and more: every label by all). Most
    /// labels are far from any flip, and the experiments a rollout no longer judges are the
    /// ensemble's cost (docs/labels.md "P(safe)", docs/benchmarks.md "The label ensemble").
    pub screen_rollouts: u32,
}

/// Smallest margin a rollout draws: a margin of 0 would turn the rule off.
pub const MARGIN_FLOOR: f64 = 0.01;
/// Largest margin a rollout draws: a margin of ½ would drag every block resting on the target.
pub const MARGIN_CEILING: f64 = 0.49;

impl Default for EnsembleConfig {
    fn default() -> Self {
        EnsembleConfig {
            rollouts: 0,
            extent_tolerance_m: 0.0003,
            friction_spread: 0.15,
            pose_offset_m: 0.0002,
            margin_spread: DEFAULT_MARGIN_SPREAD,
            mujoco_rollouts: DEFAULT_MUJOCO_ROLLOUTS,
            screen_rollouts: DEFAULT_SCREEN_ROLLOUTS,
        }
    }
}

/// The load split's default spread (docs/labels.md "P(safe)", sized on the dev cut of
/// docs/checks/issue-47-dev).
pub const DEFAULT_MARGIN_SPREAD: f64 = 0.15;

/// Rollouts judged in MuJoCo too by default (docs/labels.md "P(safe)").
pub const DEFAULT_MUJOCO_ROLLOUTS: u32 = 0;

/// Screening rollouts by default (docs/labels.md "P(safe)", sized in docs/benchmarks.md "The
/// label ensemble").
pub const DEFAULT_SCREEN_ROLLOUTS: u32 = 2;

/// Most rollouts per scene a spec may ask for: each is a whole labelling of the scene.
pub const MAX_ROLLOUTS: u32 = 64;

/// Rollouts per scene in every preset, and when `[labels.ensemble]` names none: `p_safe` in
/// twelfths, sized with the screen ([`DEFAULT_SCREEN_ROLLOUTS`]) for its calibration and
/// cost (docs/checks/issue-47-dev "Generator 11", docs/benchmarks.md "The label ensemble").
pub const DEFAULT_ROLLOUTS: u32 = 12;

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
        if self.mujoco_rollouts > self.rollouts && !self.is_off() {
            return Err(PlanError::config(
                "label.ensemble.mujoco_rollouts",
                format!(
                    "expected at most the {} rollouts, got {}",
                    self.rollouts, self.mujoco_rollouts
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
        within(
            "label.ensemble.margin_spread",
            self.margin_spread,
            0.0,
            MARGIN_CEILING,
            "(share)",
        )?;
        Ok(())
    }

    /// Rollout `k`'s load-share margin for a nominal margin `nominal`, from a uniform draw
    /// `u` in [0, 1): the nominal one with the rule off or no spread.
    pub fn rollout_margin(&self, nominal: f64, u: f64) -> f64 {
        if nominal <= 0.0 || self.margin_spread <= 0.0 {
            return nominal;
        }
        let m = nominal + self.margin_spread * (2.0 * u - 1.0);
        m.clamp(MARGIN_FLOOR, MARGIN_CEILING)
    }

    /// Whether rollout `k` (from 0) is the first after the screening ones, where the labels
    /// the screen settled stop being judged.
    pub fn screen_ends_at(&self, k: u32) -> bool {
        self.screen_rollouts > 0 && k == self.screen_rollouts
    }

    /// Whether a load share `share` (the largest a nominal pull's held target carries) lies
    /// within the cuts the rollouts' margins span around the nominal margin `nominal`: the
    /// margin draw alone can flip that pull's verdict, so the screen does not stop it.
    pub fn margin_can_flip(&self, nominal: f64, share: f64) -> bool {
        if nominal <= 0.0 || self.margin_spread <= 0.0 {
            return false;
        }
        let (lo, hi) = (
            self.rollout_margin(nominal, 0.0),
            self.rollout_margin(nominal, 1.0),
        );
        (0.5 - hi..=0.5 - lo).contains(&share)
    }

    /// Whether a `p_safe` counts as borderline ([`P_SAFE_BORDERLINE`]).
    pub fn split(p_safe: f64) -> bool {
        p_safe > P_SAFE_BORDERLINE && p_safe < 1.0 - P_SAFE_BORDERLINE
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rollout_margin_spans_the_spread_inside_the_bounds_and_is_nominal_when_off() {
        let e = EnsembleConfig {
            margin_spread: 0.15,
            ..EnsembleConfig::default()
        };
        assert_eq!(e.rollout_margin(0.3, 0.0), 0.3 - 0.15);
        assert!((e.rollout_margin(0.3, 0.5) - 0.3).abs() < 1e-12);
        assert!((e.rollout_margin(0.3, 1.0) - 0.45).abs() < 1e-12);
        assert_eq!(e.rollout_margin(0.45, 1.0), MARGIN_CEILING);
        assert_eq!(e.rollout_margin(0.05, 0.0), MARGIN_FLOOR);
        // The rule off stays off; no spread is the nominal margin.
        assert_eq!(e.rollout_margin(0.0, 0.9), 0.0);
        let none = EnsembleConfig {
            margin_spread: 0.0,
            ..e
        };
        assert_eq!(none.rollout_margin(0.3, 0.9), 0.3);
        // The cuts drawn around margin 0.3 span [0.05, 0.35].
        assert!(e.margin_can_flip(0.3, 0.34) && e.margin_can_flip(0.3, 0.06));
        assert!(!e.margin_can_flip(0.3, 0.4) && !e.margin_can_flip(0.3, 0.01));
        assert!(!none.margin_can_flip(0.3, 0.2), "no spread, no flip");
        assert!(!e.margin_can_flip(0.0, 0.2), "the rule off");
    }
}
