//! Rapier's world settings, shared by settling, deletions and pulls, with their checks.

use serde::{Deserialize, Serialize};

use super::*;

/// Rapier world settings shared by settling, deletion and extraction. Every field is read
/// from a spec: a stored spec of an earlier generator version is upgraded first
/// (`versions::StoredGeneration::upgrade`), so no field has a serde default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhysicsConfig {
    /// Time step (s): with the contact softness below, a tall tower sinks far less than the
    /// label thresholds; Rapier's default step sinks it past them (docs/physics.md "World").
    pub dt_s: f64,
    /// Solver iterations per step: enough at this step and softness (docs/physics.md "World").
    pub solver_iterations: usize,
    /// Contact spring frequency between dynamic bodies (Hz): sub-millimetre sink, no creep
    /// (docs/physics.md "World").
    pub contact_hz: f64,
    /// Contact spring frequency against the fixed table (Hz): twice the block-block value, as
    /// Rapier does by default, so piles do not push into the floor.
    pub static_contact_hz: f64,
    /// Contact damping ratio. ζ = 10 (Rapier's default) keeps stacks from wedging and creeping.
    pub contact_damping: f64,
    /// Gravity (m/s², acting along −z).
    pub gravity_mps2: f64,
    /// Half side of the square physics table (m). Large enough that a collapsing 8-layer tower's
    /// blocks stay on it instead of falling away (a falling block would read as a huge "disturbance"
    /// long after the event, and costs steps); scenes are generated in the central 0.4 m.
    pub table_half_extent_m: f64,
    /// Block friction for settling and deletion labels when a block sets none (medium, thesis).
    pub default_friction: f64,
    /// Restitution of every contact: wooden blocks barely bounce and bounces only add settle time.
    pub restitution: f64,
    /// Settled when every block is below this speed (m/s) ...
    pub settle_speed_mps: f64,
    /// ... and below this spin (rad/s), for `settle_window_s`, or every block sleeps.
    pub settle_spin_radps: f64,
    /// How long the speeds must stay below the settle thresholds (s).
    pub settle_window_s: f64,
    /// Simulate at least this long before testing for rest (s): at t = 0 every speed is zero.
    pub settle_min_s: f64,
    /// Give up settling after this long (s): generous, far past what a full tower needs
    /// (docs/physics.md "Scene rejection").
    pub settle_max_s: f64,
    /// Reject a scene whose settled pose is farther than this from its generated pose (m, max
    /// corner displacement): it is not the scene that was asked for.
    pub settle_max_drift_m: f64,
    /// Any speed above this (m/s) is a numerical blow-up, not physics (a 1 m fall gives 4.4 m/s).
    pub blow_up_speed_mps: f64,
    /// Rapier's contact recycling: a pair whose relative pose drifted less than
    /// 0.05 × `length_unit` (1 m here, so 50 mm) since its last full narrow-phase update keeps
    /// its old contact points — two thirds of a Jenga block, so off (docs/physics.md "Contact
    /// recycling"). Specs stored before the field existed ran with it on
    /// (`versions::GeneratorVersion::V3`).
    pub contact_recycling: bool,
    /// How near (m) two colliders must come before Rapier makes speculative contacts between
    /// them. Rapier's 20 mm default is more than a Jenga layer (15 mm), so every block carried
    /// inert contacts with the blocks two layers away; 5 mm still covers a block falling at
    /// 1.2 m/s for one step (docs/physics.md "Prediction distance"). Specs stored before the
    /// field existed ran with 20 mm (`versions::GeneratorVersion::V6`).
    pub prediction_distance_m: f64,
}

impl Default for PhysicsConfig {
    fn default() -> Self {
        PhysicsConfig {
            dt_s: 1.0 / 240.0,
            solver_iterations: 4,
            contact_hz: 100.0,
            static_contact_hz: 200.0,
            contact_damping: 10.0,
            gravity_mps2: 9.81,
            table_half_extent_m: 1.0,
            default_friction: 0.5,
            restitution: 0.0,
            settle_speed_mps: 1e-3,
            settle_spin_radps: 1e-2,
            settle_window_s: 0.1,
            settle_min_s: 0.25,
            settle_max_s: 4.0,
            settle_max_drift_m: 0.005,
            blow_up_speed_mps: 50.0,
            contact_recycling: false,
            prediction_distance_m: 0.005,
        }
    }
}

impl PhysicsConfig {
    /// Checks every field; errors name the field.
    pub fn validate(&self) -> Result<()> {
        within("physics.dt_s", self.dt_s, MIN_DT_S, 0.02, "s")?;
        if self.solver_iterations == 0 || self.solver_iterations > 64 {
            return Err(PlanError::config(
                "physics.solver_iterations",
                "expected 1..=64",
            ));
        }
        positive("physics.contact_hz", self.contact_hz)?;
        positive("physics.static_contact_hz", self.static_contact_hz)?;
        positive("physics.contact_damping", self.contact_damping)?;
        positive("physics.table_half_extent_m", self.table_half_extent_m)?;
        positive("physics.settle_speed_mps", self.settle_speed_mps)?;
        positive("physics.settle_spin_radps", self.settle_spin_radps)?;
        within(
            "physics.settle_max_s",
            self.settle_max_s,
            0.01,
            MAX_WINDOW_S,
            "s",
        )?;
        within(
            "physics.settle_min_s",
            self.settle_min_s,
            0.0,
            self.settle_max_s,
            "s (and at most settle_max_s)",
        )?;
        within(
            "physics.settle_window_s",
            self.settle_window_s,
            0.0,
            self.settle_max_s,
            "s (and at most settle_max_s)",
        )?;
        positive("physics.settle_max_drift_m", self.settle_max_drift_m)?;
        positive("physics.blow_up_speed_mps", self.blow_up_speed_mps)?;
        within(
            "physics.prediction_distance_m",
            self.prediction_distance_m,
            0.0,
            0.1,
            "m",
        )?;
        if !self.gravity_mps2.is_finite() || self.gravity_mps2 < 0.0 {
            return Err(PlanError::config("physics.gravity_mps2", "expected >= 0"));
        }
        if !(0.0..=10.0).contains(&self.default_friction) {
            return Err(PlanError::config(
                "physics.default_friction",
                "expected a friction coefficient in [0, 10]",
            ));
        }
        if !(0.0..=1.0).contains(&self.restitution) {
            return Err(PlanError::config("physics.restitution", "expected [0, 1]"));
        }
        Ok(())
    }

    /// Number of steps covering `seconds`.
    pub fn steps_for(&self, seconds: f64) -> usize {
        (seconds / self.dt_s).round().max(1.0) as usize
    }
}

/// Finest time step a spec may ask for (s): 4 kHz, 16 times the default's step count; finer
/// buys nothing the label thresholds can see (docs/physics.md "World") and multiplies the work.
pub const MIN_DT_S: f64 = 0.000_25;

/// Longest simulated window of any one phase (settling, deletion) a spec may ask for (s): far
/// past what any settle or deletion needs, so a typo cannot make a task run for ever.
pub const MAX_WINDOW_S: f64 = 30.0;
