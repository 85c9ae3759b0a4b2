//! Every physics and labelling setting with its default, in one place; each says why, and the
//! doc section that holds the measurement behind it (docs/labels.md defines the labels,
//! docs/physics.md holds the measurements).

use serde::{Deserialize, Serialize};

use crate::error::{PlanError, Result};
use farm_schemas::ExtractionModel;
use farm_schemas::{ExtractionOutcome, Friction};

mod ensemble;
mod physics;
mod speed;
#[cfg(test)]
mod tests;

pub use ensemble::{EnsembleConfig, DEFAULT_ROLLOUTS, MAX_ROLLOUTS, P_SAFE_BORDERLINE};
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

/// Label thresholds, durations and frictions (docs/labels.md); defaults are the thesis'
/// values. As [`PhysicsConfig`], no field has a serde default but `friction_skew`, which is
/// written only when on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LabelConfig {
    /// Deletion window (s), thesis §4.1.2. Labels read the peak over the window, not its end:
    /// fallen blocks are often at rest again by 0.25 s.
    pub agnostic_duration_s: f64,
    /// Deletion: a block is disturbed above this max corner displacement (m): well above what
    /// a stable tower's deletions move, well below the unstable cases (docs/physics.md
    /// "Skill-agnostic (deletion)").
    pub displacement_threshold_m: f64,
    /// Deletion: a block is disturbed above this peak |Δv| (m/s), chosen as the displacement
    /// threshold is (docs/physics.md "Skill-agnostic (deletion)").
    pub velocity_threshold_mps: f64,
    /// Extraction distance (m), thesis §4.1.2.
    pub extraction_distance_m: f64,
    /// Extraction acceleration from rest (m/s²): 0.1 m/s² covers exactly 0.2 m in 2 s, the
    /// consistent reading of the thesis' "0.2 m ... 0.1 m/s² ... in 2 seconds".
    pub extraction_accel_mps2: f64,
    /// Extraction: another block is disturbed above this final corner displacement (m): it
    /// separates the clearly safe from the clearly unsafe hand-built cases in both engines
    /// (docs/physics.md "Skill-specific (extraction)").
    pub extraction_threshold_m: f64,
    /// Friction coefficients for the low / medium / high settings.
    pub frictions: [f64; 3],
    /// Which scenarios get skill-specific labels.
    pub skill_mode: SkillMode,
    /// How an extraction is simulated (job spec `[labels] extraction`; docs/labels.md
    /// "Extraction models").
    pub extraction: ExtractionModel,
    /// A label is borderline when its deciding magnitude lies within this factor of its
    /// threshold (between threshold / r and threshold × r): the clear hand-built cases fall
    /// outside the band and the ones the engines call marginal inside (docs/labels.md
    /// "Borderline").
    pub borderline_ratio: f64,
    /// Cross-check every scenario of the first N scenes of each (type, param) in MuJoCo
    /// physics (job spec `[labels] cross_check`, `farm label --cross-check N`); 0 = off.
    pub cross_check_scenes_per_param: u32,
    /// The friction-skew check (job spec `[labels] friction_skew`, `farm label --friction-skew
    /// D`; 0 = off): every extraction is run twice more, once with the target's contacts at
    /// µ(1 + D) and every other contact at µ(1 − D), once the other way round, and a label whose
    /// verdict changes is borderline. Why: whether a block resting on the driven target comes
    /// along depends on a statically indeterminate split of its weight, which a few per cent
    /// of friction can flip (docs/labels.md "The friction-skew check").
    #[serde(default, skip_serializing_if = "is_zero")]
    pub friction_skew: f64,
    /// The load-share rule (job spec `[labels] load_share_margin`, `farm label
    /// --load-share-margin M`; 0 = off; `kinematic` only): before the sideways pulls at each
    /// friction the target is held still for [`LOAD_SHARE_HOLD_S`], and a block resting on it
    /// whose support the target then carries at least ½ − M of counts as dragged, whatever its
    /// displacement. Why: a driven target drags a block resting on it once it carries more
    /// than half of that block's support, and that split is statically indeterminate — engines
    /// and real tolerances settle it differently — so a sideways pull is called safe only if
    /// it stays safe when the target carries up to M more (docs/labels.md "The load-share
    /// rule"; the measurements behind the default: docs/physics.md "Rules on the load share").
    /// Unset in a spec, the model's default ([`default_load_share_margin`]).
    pub load_share_margin: f64,
    /// The ensemble behind each label's `p_safe` (job spec `[labels.ensemble]`; docs/labels.md
    /// "P(safe)"); off (`rollouts = 0`) leaves the labels exactly the nominal ones and is not
    /// written, so specs and manifests without it are unchanged.
    #[serde(default, skip_serializing_if = "EnsembleConfig::is_off")]
    pub ensemble: EnsembleConfig,
    /// The labeller's speed techniques (docs/labels.md "Speed"); both off before generator
    /// version 6.
    pub speed: SpeedConfig,
    /// Whether the MuJoCo referee also judges a sideways pull by the load-share rule on its own
    /// shares (unsafe when its largest share reaches the cut, whatever moved), as it did before
    /// generator version 7. Off, the referee judges as the thesis defines the label, by the
    /// other blocks' displacement alone, and its share is reported beside the verdict, so
    /// agreement with it is not the rule agreeing with itself (docs/labels.md "The
    /// cross-check (MuJoCo referee)").
    pub cross_check_rule: bool,
    /// Whether the referee collides its blocks as convex meshes (since generator version 7)
    /// rather than with MuJoCo's box primitive: its box-box contacts let Rapier-settled towers
    /// that stand on one block topple with nothing pulled, so half the Jenga triples got no
    /// verdict (docs/physics.md "The referee's blocks as convex meshes").
    pub cross_check_meshes: bool,
    /// The step a deletion is simulated at (s; 0 in a spec is `physics.dt_s`, as before
    /// generator version 8, resolved once by `GenSpec::resolve_steps`): 5 ms by default, the Bullet step V-REP recommends and the thesis' deletion labels
    /// were made at, where settling and the pulls keep `physics.dt_s` (what it moved:
    /// docs/benchmarks.md "Labelling speed").
    pub deletion_step_s: f64,
    /// How many times the settle thresholds (`physics.settle_speed_mps`, `…_spin_radps`) a
    /// deletion's rest test allows (`speed.rest_stop`; 1 before generator version 8): 20 by
    /// default, 2 cm/s and 0.2 rad/s, a quarter of the velocity threshold, since a block that
    /// slow for 0.1 s moves nothing further a label can see; at most 50 (5 cm/s).
    pub deletion_rest_scale: f64,
}

/// The load-share rule's margin for `kinematic` unless a spec says otherwise (cut 0.2: a block
/// resting on the held target with a fifth of its support on it counts as dragged): the
/// smallest margin whose Jenga directional labels agree best with both displacement-judging
/// engines, MuJoCo and Bullet, over every triple judged (docs/physics.md "Choosing the default
/// against displacement"). Until generator version 7 it was 0.15, whose safe fractions come
/// closest to the thesis' Table 4.2; stored specs name theirs.
pub const DEFAULT_LOAD_SHARE_MARGIN: f64 = 0.3;

/// How long the target is held still before its load shares are read (s): long past the time
/// the shares take to settle (docs/physics.md, "Rules on the load share").
pub const LOAD_SHARE_HOLD_S: f64 = 0.3;

/// The MuJoCo referee's time step (s): with its contact settings a full Jenga tower stays far
/// inside the label thresholds; half the step holds it a little better at twice the steps per
/// simulated second (docs/physics.md "Cross-checking against MuJoCo (the referee)").
pub const REFEREE_TIMESTEP_S: f64 = 0.004;

/// How long the referee lets the Rapier-settled scene rest before any experiment (s): the two
/// engines' contacts sit at slightly different depths.
pub const REFEREE_SETTLE_S: f64 = 0.5;

/// Half-width of the borderline band around the load-share rule's cut (a share, absolute).
/// A choice, not a measurement: the rule's own resolution, a tenth of the share range
/// between an unloaded target (0) and a target carrying half.
pub const LOAD_SHARE_BAND: f64 = 0.05;

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

impl Default for LabelConfig {
    fn default() -> Self {
        LabelConfig {
            agnostic_duration_s: 0.25,
            displacement_threshold_m: 0.005,
            velocity_threshold_mps: 0.08,
            extraction_distance_m: 0.2,
            extraction_accel_mps2: 0.1,
            extraction_threshold_m: 0.005,
            frictions: [0.2, 0.5, 0.8],
            skill_mode: SkillMode::Off,
            extraction: ExtractionModel::default(),
            borderline_ratio: 2.0,
            cross_check_scenes_per_param: 0,
            friction_skew: 0.0,
            load_share_margin: default_load_share_margin(ExtractionModel::default()),
            ensemble: EnsembleConfig::default(),
            speed: SpeedConfig::default(),
            cross_check_rule: false,
            cross_check_meshes: true,
            deletion_step_s: DELETION_STEP_S,
            deletion_rest_scale: DELETION_REST_SCALE,
        }
    }
}

/// A deletion's default step (s): V-REP's recommended Bullet step, at which the thesis'
/// deletion labels were made (docs/labels.md "Speed").
pub const DELETION_STEP_S: f64 = 0.005;

/// A deletion's default rest-test scale over the settle thresholds (docs/benchmarks.md
/// "Labelling speed" holds what each scale moved).
pub const DELETION_REST_SCALE: f64 = 20.0;

/// The load-share margin a model labels with unless a spec sets one — the one place this
/// default lives (`JobSpec::resolve_generation` and [`LabelConfig::for_model`] use it): the
/// rule holds the target as `kinematic` does, so it is on for that model only.
pub fn default_load_share_margin(model: ExtractionModel) -> f64 {
    match model {
        ExtractionModel::Kinematic => DEFAULT_LOAD_SHARE_MARGIN,
        ExtractionModel::Gripper | ExtractionModel::Pull => 0.0,
    }
}

impl LabelConfig {
    /// The default configuration labelling with `model`, its own load-share default included.
    pub fn for_model(model: ExtractionModel) -> Self {
        LabelConfig {
            extraction: model,
            load_share_margin: default_load_share_margin(model),
            ..LabelConfig::default()
        }
    }

    /// Friction coefficient of a setting.
    pub fn mu(&self, f: Friction) -> f64 {
        match f {
            Friction::Low => self.frictions[0],
            Friction::Medium => self.frictions[1],
            Friction::High => self.frictions[2],
        }
    }

    /// A deletion's deciding magnitude in units of its thresholds: stable exactly when ≤ 1.
    pub fn deletion_severity(&self, max_displacement_m: f64, peak_dv_mps: f64) -> f64 {
        (max_displacement_m / self.displacement_threshold_m)
            .max(peak_dv_mps / self.velocity_threshold_mps)
    }

    /// Whether a magnitude is within the borderline band of its threshold.
    pub fn is_borderline(&self, value: f64, threshold: f64) -> bool {
        let r = self.borderline_ratio;
        value >= threshold / r && value <= threshold * r
    }

    /// The (target, rest) friction pairs of the friction-skew check at `mu`: target high, then
    /// target low; empty when the check is off.
    pub fn skewed_frictions(&self, mu: f64) -> Vec<(f64, f64)> {
        let d = self.friction_skew;
        if d == 0.0 {
            return Vec::new();
        }
        vec![
            (mu * (1.0 + d), mu * (1.0 - d)),
            (mu * (1.0 - d), mu * (1.0 + d)),
        ]
    }

    /// Whether the scenes with this key are cross-checked in MuJoCo physics.
    pub fn cross_check_selected(&self, key: farm_schemas::SceneKey) -> bool {
        key.ordinal < self.cross_check_scenes_per_param
    }

    /// The load share at or above which a block resting on the held target counts as dragged
    /// (`load_share_margin`); `None` when the rule is off.
    pub fn load_share_cut(&self) -> Option<f64> {
        // Only `kinematic` holds the target (`validate` refuses the rule with another model).
        (self.load_share_margin > 0.0 && self.extraction == ExtractionModel::Kinematic)
            .then_some(0.5 - self.load_share_margin)
    }

    /// Whether the labeller's side of a directional outcome is in the borderline band. A label
    /// its displacement already makes unsafe is judged by that displacement alone. Otherwise,
    /// under the load-share rule, the share within [`LOAD_SHARE_BAND`] of the cut is; and a
    /// label the share made unsafe is judged by its share only.
    pub fn extraction_in_band(&self, o: &ExtractionOutcome) -> bool {
        self.extraction_magnitudes_in_band(o.max_displacement_m, o.load_share)
    }

    /// [`LabelConfig::extraction_in_band`] on the two deciding magnitudes themselves, so the
    /// referee's verdict (`CrossCheckOutcome`) is judged by the same band.
    pub fn extraction_magnitudes_in_band(
        &self,
        max_displacement_m: f64,
        load_share: Option<f64>,
    ) -> bool {
        let t = self.extraction_threshold_m;
        let by_displacement = self.is_borderline(max_displacement_m, t);
        match (self.load_share_cut(), load_share) {
            (Some(cut), Some(s)) if max_displacement_m <= t => {
                (s - cut).abs() < LOAD_SHARE_BAND || (s < cut && by_displacement)
            }
            _ => by_displacement,
        }
    }

    /// The physics a deletion runs with: its own step ([`LabelConfig::deletion_step_s`]) and
    /// its rest thresholds ([`LabelConfig::deletion_rest_scale`]); settling and pulls keep
    /// `physics` as it is.
    pub fn deletion_physics(&self, physics: &PhysicsConfig) -> PhysicsConfig {
        debug_assert!(
            self.deletion_step_s > 0.0,
            "resolved by GenSpec::resolve_steps"
        );
        PhysicsConfig {
            dt_s: self.deletion_step_s,
            settle_speed_mps: physics.settle_speed_mps * self.deletion_rest_scale,
            settle_spin_radps: physics.settle_spin_radps * self.deletion_rest_scale,
            ..physics.clone()
        }
    }

    /// Time to cover the extraction distance from rest at the configured acceleration (s).
    pub fn extraction_duration_s(&self) -> f64 {
        (2.0 * self.extraction_distance_m / self.extraction_accel_mps2).sqrt()
    }

    /// Checks every field; errors name the field.
    pub fn validate(&self) -> Result<()> {
        within(
            "label.agnostic_duration_s",
            self.agnostic_duration_s,
            1e-3,
            MAX_WINDOW_S,
            "s",
        )?;
        positive(
            "label.displacement_threshold_m",
            self.displacement_threshold_m,
        )?;
        positive("label.velocity_threshold_mps", self.velocity_threshold_mps)?;
        positive("label.extraction_distance_m", self.extraction_distance_m)?;
        positive("label.extraction_accel_mps2", self.extraction_accel_mps2)?;
        positive("label.extraction_threshold_m", self.extraction_threshold_m)?;
        for (i, f) in self.frictions.iter().enumerate() {
            if !f.is_finite() || *f < 0.0 {
                return Err(PlanError::config(
                    &format!("label.frictions[{i}]"),
                    format!("expected a friction coefficient >= 0, got {f}"),
                ));
            }
        }
        if !(self.borderline_ratio.is_finite() && (1.0..=100.0).contains(&self.borderline_ratio)) {
            return Err(PlanError::config(
                "label.borderline_ratio",
                format!("expected 1..=100, got {}", self.borderline_ratio),
            ));
        }
        if self.cross_check_scenes_per_param > 100_000 {
            return Err(PlanError::config(
                "label.cross_check_scenes_per_param",
                format!(
                    "expected at most 100000 scenes per param, got {}",
                    self.cross_check_scenes_per_param
                ),
            ));
        }
        if !(self.friction_skew.is_finite() && (0.0..0.5).contains(&self.friction_skew)) {
            return Err(PlanError::config(
                "label.friction_skew",
                format!(
                    "expected a relative skew in [0, 0.5), got {}",
                    self.friction_skew
                ),
            ));
        }
        if !(self.load_share_margin.is_finite() && (0.0..0.5).contains(&self.load_share_margin)) {
            return Err(PlanError::config(
                "label.load_share_margin",
                format!(
                    "expected a share margin in [0, 0.5), got {}",
                    self.load_share_margin
                ),
            ));
        }
        if self.load_share_margin > 0.0 && self.extraction != ExtractionModel::Kinematic {
            return Err(PlanError::config(
                "label.load_share_margin",
                format!(
                    "the rule holds the target as the kinematic model does; got extraction = {}",
                    self.extraction.as_str()
                ),
            ));
        }
        if self.load_share_margin > 0.0 && self.friction_skew > 0.0 {
            return Err(PlanError::config(
                "label.load_share_margin",
                "cannot be combined with label.friction_skew (both judge the same load split); \
                 set load_share_margin = 0 to run the friction-skew check",
            ));
        }
        self.ensemble.validate()?;
        within(
            "label.deletion_step_s",
            self.deletion_step_s,
            MIN_DT_S,
            0.02_f64.min(self.agnostic_duration_s),
            "s (at most agnostic_duration_s; 0 in a spec is the physics step)",
        )?;
        within(
            "label.deletion_rest_scale",
            self.deletion_rest_scale,
            1.0,
            50.0,
            "times the settle thresholds",
        )?;
        if self.extraction_duration_s() > 30.0 {
            return Err(PlanError::config(
                "label.extraction_accel_mps2",
                "extraction would take more than 30 s of simulated time",
            ));
        }
        Ok(())
    }
}

fn within(field: &str, v: f64, lo: f64, hi: f64, unit: &str) -> Result<()> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(PlanError::config(
            field,
            format!("expected {lo}..={hi} {unit}, got {v}"),
        ))
    }
}

fn positive(field: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(PlanError::config(
            field,
            format!("expected a positive number, got {v}"),
        ))
    }
}
