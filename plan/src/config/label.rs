//! The label settings, grouped by the experiment that reads them (deletion, extraction, the
//! load-share rule, the ensemble, the referee), with their defaults, bounds and the derived
//! quantities every labeller shares (docs/labels.md defines each one).

use serde::{Deserialize, Serialize};

use super::{positive, within, EnsembleConfig, PhysicsConfig, SkillMode, SpeedConfig, MIN_DT_S};
use super::{MAX_WINDOW_S, REFEREE_MAX_SCENES};
use crate::error::{PlanError, Result};
use farm_schemas::{ExtractionModel, ExtractionOutcome, Friction};

/// Every labelling setting (docs/labels.md); the thresholds are the thesis' values. No field
/// has a serde default: a spec of the current version names every one, and an older one is
/// brought here by `StoredGeneration::upgrade`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LabelConfig {
    /// The skill-agnostic label (thesis §4.1.2): delete the target, see what moves.
    pub deletion: DeletionConfig,
    /// The skill-specific labels: pull the target 0.2 m in each direction at each friction.
    pub extraction: ExtractionConfig,
    /// The load-share rule on sideways pulls (`kinematic` only).
    pub load_share: LoadShareConfig,
    /// The ensemble behind each label's `p_safe` (docs/labels.md "P(safe)"); `rollouts = 0`
    /// is off and leaves the labels exactly the nominal ones.
    pub ensemble: EnsembleConfig,
    /// The MuJoCo referee's cross-check (docs/labels.md "The cross-check (MuJoCo referee)").
    pub referee: RefereeConfig,
    /// The labeller's speed techniques (docs/labels.md "Speed"); all off before generator
    /// version 6.
    pub speed: SpeedConfig,
    /// A label is borderline when its deciding magnitude lies within this factor of its
    /// threshold (between threshold / r and threshold × r): the clear hand-built cases fall
    /// outside the band and the ones the engines call marginal inside (docs/labels.md
    /// "Borderline").
    pub borderline_ratio: f64,
}

/// The deletion experiment (`[generation.label.deletion]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DeletionConfig {
    /// The window (s), thesis §4.1.2. Labels read the peak over the window, not its end:
    /// fallen blocks are often at rest again by 0.25 s.
    pub duration_s: f64,
    /// A block is disturbed above this max corner displacement (m): well above what a stable
    /// tower's deletions move, well below the unstable cases (docs/physics.md "Skill-agnostic
    /// (deletion)").
    pub displacement_threshold_m: f64,
    /// A block is disturbed above this peak |Δv| (m/s), chosen as the displacement threshold
    /// is (docs/physics.md "Skill-agnostic (deletion)").
    pub velocity_threshold_mps: f64,
    /// The step a deletion is simulated at (s; 0 in a spec is `physics.dt_s`, as before
    /// generator version 8, resolved once by `GenSpec::resolve_steps`): 5 ms by default, the
    /// Bullet step V-REP recommends and the thesis' deletion labels were made at, where
    /// settling and the pulls keep `physics.dt_s` (what it moved: docs/benchmarks.md
    /// "Labelling speed").
    pub step_s: f64,
    /// How many times the settle thresholds (`physics.settle_speed_mps`, `…_spin_radps`) a
    /// deletion's rest test allows (`speed.rest_stop`; 1 before generator version 8): 20 by
    /// default, 2 cm/s and 0.2 rad/s, a quarter of the velocity threshold, since a block that
    /// slow for 0.1 s moves nothing further a label can see; at most 50 (5 cm/s).
    pub rest_scale: f64,
}

/// The extraction experiments (`[generation.label.extraction]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExtractionConfig {
    /// How an extraction is simulated (job spec `[labels] extraction`; docs/labels.md
    /// "Extraction models").
    pub model: ExtractionModel,
    /// Which scenarios get directional labels.
    pub skill_mode: SkillMode,
    /// Extraction distance (m), thesis §4.1.2.
    pub distance_m: f64,
    /// Acceleration from rest (m/s²): 0.1 m/s² covers exactly 0.2 m in 2 s, the consistent
    /// reading of the thesis' "0.2 m ... 0.1 m/s² ... in 2 seconds".
    pub accel_mps2: f64,
    /// Another block is disturbed above this final corner displacement (m): it separates the
    /// clearly safe from the clearly unsafe hand-built cases in both engines (docs/physics.md
    /// "Skill-specific (extraction)").
    pub threshold_m: f64,
    /// Friction coefficients for the low / medium / high settings.
    pub frictions: [f64; 3],
    /// The friction-skew check (job spec `[labels] friction_skew`, `farm label
    /// --friction-skew D`; 0 = off): every extraction is run twice more, once with the target's
    /// contacts at µ(1 + D) and every other contact at µ(1 − D), once the other way round, and
    /// a label whose verdict changes is borderline. Why: whether a block resting on the driven
    /// target comes along depends on a statically indeterminate split of its weight, which a
    /// few per cent of friction can flip (docs/labels.md "The friction-skew check").
    pub friction_skew: f64,
}

/// The load-share rule (`[generation.label.load_share]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoadShareConfig {
    /// The margin M (job spec `[labels] load_share_margin`, `farm label --load-share-margin
    /// M`; 0 = off; `kinematic` only): before the sideways pulls at each friction the target is
    /// held still for [`LOAD_SHARE_HOLD_S`], and a block resting on it whose support the target
    /// then carries at least ½ − M of counts as dragged, whatever its displacement. Why: a
    /// driven target drags a block resting on it once it carries more than half of that
    /// block's support, and that split is statically indeterminate — engines and real
    /// tolerances settle it differently — so a sideways pull is called safe only if it stays
    /// safe when the target carries up to M more (docs/labels.md "The load-share rule"; the
    /// measurements behind the default: docs/physics.md "Rules on the load share"). Unset in a
    /// spec, the model's default ([`default_load_share_margin`]).
    pub margin: f64,
    /// The drag gate (m; 0 = none, as before generator version 12): a block at or above the
    /// cut counts as dragged only where μ × share × travel reaches this, the work the target's
    /// friction does on it over the pull per unit of its weight, with travel how far the target
    /// moves before its footprint leaves the block's. Why: the engines that judge by
    /// displacement drag such a load by creeping, which grows with the friction force and the
    /// time in contact, so a pull across the layer above, which clears the block after one
    /// block's width, at low friction leaves it where an along pull drags it (docs/labels.md
    /// "The load-share rule", sized in docs/checks/issue-47-dev "Generator 12").
    pub min_drag_work_m: f64,
}

impl Default for LoadShareConfig {
    /// The `kinematic` model's: the rule on, with the drag gate.
    fn default() -> Self {
        LoadShareConfig {
            margin: DEFAULT_LOAD_SHARE_MARGIN,
            min_drag_work_m: DEFAULT_MIN_DRAG_WORK_M,
        }
    }
}

/// The MuJoCo referee (`[generation.label.referee]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RefereeConfig {
    /// Cross-check every scenario of the first N scenes of each (type, param) in MuJoCo
    /// physics (job spec `[labels] cross_check`, `farm label --cross-check N`); 0 = off.
    pub scenes_per_param: u32,
    /// Whether the referee also judges a sideways pull by the load-share rule on its own
    /// shares (unsafe when its largest share reaches the cut, whatever moved), as it did before
    /// generator version 7. Off, the referee judges as the thesis defines the label, by the
    /// other blocks' displacement alone, and its share is reported beside the verdict, so
    /// agreement with it is not the rule agreeing with itself (docs/labels.md "The
    /// cross-check (MuJoCo referee)").
    pub rule: bool,
    /// Whether the referee collides its blocks as convex meshes (since generator version 7)
    /// rather than with MuJoCo's box primitive: its box-box contacts let Rapier-settled towers
    /// that stand on one block topple with nothing pulled, so half the Jenga triples got no
    /// verdict (docs/physics.md "The referee's blocks as convex meshes").
    pub meshes: bool,
}

/// The load-share rule's margin for `kinematic` unless a spec says otherwise (cut 0.2: a block
/// resting on the held target with a fifth of its support on it counts as dragged): the
/// smallest margin whose Jenga directional labels agree best with both displacement-judging
/// engines, MuJoCo and Bullet, over every triple judged (docs/physics.md "Choosing the default
/// against displacement"); stored specs name theirs.
pub const DEFAULT_LOAD_SHARE_MARGIN: f64 = 0.3;

/// The drag gate's default (m): the best agreement with the engines' consensus on the issue
/// 47 dev cut (docs/checks/issue-47-dev "Generator 12").
pub const DEFAULT_MIN_DRAG_WORK_M: f64 = 0.002;

/// How long the target is held still before its load shares are read (s): long past the time
/// the shares take to settle (docs/physics.md, "Rules on the load share").
pub const LOAD_SHARE_HOLD_S: f64 = 0.3;

/// Half-width of the borderline band around the load-share rule's cut (a share, absolute).
/// A choice, not a measurement: the rule's own resolution, a tenth of the share range
/// between an unloaded target (0) and a target carrying half.
pub const LOAD_SHARE_BAND: f64 = 0.05;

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

impl Default for DeletionConfig {
    fn default() -> Self {
        DeletionConfig {
            duration_s: 0.25,
            displacement_threshold_m: 0.005,
            velocity_threshold_mps: 0.08,
            step_s: DELETION_STEP_S,
            rest_scale: DELETION_REST_SCALE,
        }
    }
}

impl Default for ExtractionConfig {
    fn default() -> Self {
        ExtractionConfig {
            model: ExtractionModel::default(),
            skill_mode: SkillMode::Off,
            distance_m: 0.2,
            accel_mps2: 0.1,
            threshold_m: 0.005,
            frictions: [0.2, 0.5, 0.8],
            friction_skew: 0.0,
        }
    }
}

impl Default for RefereeConfig {
    fn default() -> Self {
        RefereeConfig {
            scenes_per_param: 0,
            rule: false,
            meshes: true,
        }
    }
}

impl Default for LabelConfig {
    fn default() -> Self {
        LabelConfig::for_model(ExtractionModel::default())
    }
}

impl LabelConfig {
    /// The default configuration labelling with `model`, its own load-share default included.
    pub fn for_model(model: ExtractionModel) -> Self {
        LabelConfig {
            deletion: DeletionConfig::default(),
            extraction: ExtractionConfig {
                model,
                ..ExtractionConfig::default()
            },
            load_share: LoadShareConfig {
                margin: default_load_share_margin(model),
                ..LoadShareConfig::default()
            },
            ensemble: EnsembleConfig::default(),
            referee: RefereeConfig::default(),
            speed: SpeedConfig::default(),
            borderline_ratio: 2.0,
        }
    }

    /// Friction coefficient of a setting.
    pub fn mu(&self, f: Friction) -> f64 {
        let [low, medium, high] = self.extraction.frictions;
        match f {
            Friction::Low => low,
            Friction::Medium => medium,
            Friction::High => high,
        }
    }

    /// A deletion's deciding magnitude in units of its thresholds: stable exactly when ≤ 1.
    pub fn deletion_severity(&self, max_displacement_m: f64, peak_dv_mps: f64) -> f64 {
        (max_displacement_m / self.deletion.displacement_threshold_m)
            .max(peak_dv_mps / self.deletion.velocity_threshold_mps)
    }

    /// Whether a magnitude is within the borderline band of its threshold.
    pub fn is_borderline(&self, value: f64, threshold: f64) -> bool {
        let r = self.borderline_ratio;
        value >= threshold / r && value <= threshold * r
    }

    /// The (target, rest) friction pairs of the friction-skew check at `mu`: target high, then
    /// target low; empty when the check is off.
    pub fn skewed_frictions(&self, mu: f64) -> Vec<(f64, f64)> {
        let d = self.extraction.friction_skew;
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
        key.ordinal < self.referee.scenes_per_param
    }

    /// The load share at or above which a block resting on the held target counts as dragged
    /// (`load_share.margin`); `None` when the rule is off.
    pub fn load_share_cut(&self) -> Option<f64> {
        // Only `kinematic` holds the target (`validate` refuses the rule with another model).
        (self.load_share.margin > 0.0 && self.extraction.model == ExtractionModel::Kinematic)
            .then_some(0.5 - self.load_share.margin)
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
        let t = self.extraction.threshold_m;
        let by_displacement = self.is_borderline(max_displacement_m, t);
        match (self.load_share_cut(), load_share) {
            (Some(cut), Some(s)) if max_displacement_m <= t => {
                (s - cut).abs() < LOAD_SHARE_BAND || (s < cut && by_displacement)
            }
            _ => by_displacement,
        }
    }

    /// The physics a deletion runs with: its own step ([`DeletionConfig::step_s`]) and its
    /// rest thresholds ([`DeletionConfig::rest_scale`]); settling and pulls keep `physics` as
    /// it is.
    pub fn deletion_physics(&self, physics: &PhysicsConfig) -> PhysicsConfig {
        let d = &self.deletion;
        debug_assert!(d.step_s > 0.0, "resolved by GenSpec::resolve_steps");
        PhysicsConfig {
            dt_s: d.step_s,
            settle_speed_mps: physics.settle_speed_mps * d.rest_scale,
            settle_spin_radps: physics.settle_spin_radps * d.rest_scale,
            ..physics.clone()
        }
    }

    /// Time to cover the extraction distance from rest at the configured acceleration (s).
    pub fn extraction_duration_s(&self) -> f64 {
        (2.0 * self.extraction.distance_m / self.extraction.accel_mps2).sqrt()
    }

    /// Checks every field; errors name the field.
    pub fn validate(&self) -> Result<()> {
        let (d, x) = (&self.deletion, &self.extraction);
        within(
            "label.deletion.duration_s",
            d.duration_s,
            1e-3,
            MAX_WINDOW_S,
            "s",
        )?;
        positive(
            "label.deletion.displacement_threshold_m",
            d.displacement_threshold_m,
        )?;
        positive(
            "label.deletion.velocity_threshold_mps",
            d.velocity_threshold_mps,
        )?;
        within(
            "label.deletion.step_s",
            d.step_s,
            MIN_DT_S,
            0.02_f64.min(d.duration_s),
            "s (at most deletion.duration_s; 0 in a spec is the physics step)",
        )?;
        within(
            "label.deletion.rest_scale",
            d.rest_scale,
            1.0,
            50.0,
            "times the settle thresholds",
        )?;
        positive("label.extraction.distance_m", x.distance_m)?;
        positive("label.extraction.accel_mps2", x.accel_mps2)?;
        positive("label.extraction.threshold_m", x.threshold_m)?;
        for (i, f) in x.frictions.iter().enumerate() {
            if !f.is_finite() || *f < 0.0 {
                return Err(PlanError::config(
                    &format!("label.extraction.frictions[{i}]"),
                    format!("expected a friction coefficient >= 0, got {f}"),
                ));
            }
        }
        if !(x.friction_skew.is_finite() && (0.0..0.5).contains(&x.friction_skew)) {
            return Err(PlanError::config(
                "label.extraction.friction_skew",
                format!(
                    "expected a relative skew in [0, 0.5), got {}",
                    x.friction_skew
                ),
            ));
        }
        if self.extraction_duration_s() > 30.0 {
            return Err(PlanError::config(
                "label.extraction.accel_mps2",
                "extraction would take more than 30 s of simulated time",
            ));
        }
        if !(self.borderline_ratio.is_finite() && (1.0..=100.0).contains(&self.borderline_ratio)) {
            return Err(PlanError::config(
                "label.borderline_ratio",
                format!("expected 1..=100, got {}", self.borderline_ratio),
            ));
        }
        if self.referee.scenes_per_param > REFEREE_MAX_SCENES {
            return Err(PlanError::config(
                "label.referee.scenes_per_param",
                format!(
                    "expected at most {REFEREE_MAX_SCENES} scenes per param, got {}",
                    self.referee.scenes_per_param
                ),
            ));
        }
        let m = self.load_share.margin;
        if !(m.is_finite() && (0.0..0.5).contains(&m)) {
            return Err(PlanError::config(
                "label.load_share.margin",
                format!("expected a share margin in [0, 0.5), got {m}"),
            ));
        }
        let w = self.load_share.min_drag_work_m;
        if !(w.is_finite() && (0.0..=1.0).contains(&w)) {
            return Err(PlanError::config(
                "label.load_share.min_drag_work_m",
                format!("expected a length in [0, 1] m, got {w}"),
            ));
        }
        if m > 0.0 && x.model != ExtractionModel::Kinematic {
            return Err(PlanError::config(
                "label.load_share.margin",
                format!(
                    "the rule holds the target as the kinematic model does; got extraction.model = {}",
                    x.model.as_str()
                ),
            ));
        }
        if m > 0.0 && x.friction_skew > 0.0 {
            return Err(PlanError::config(
                "label.load_share.margin",
                "cannot be combined with label.extraction.friction_skew (both judge the same load \
                 split); set load_share_margin = 0 ([labels], or --load-share-margin 0) to run \
                 the friction-skew check",
            ));
        }
        self.ensemble.validate()
    }
}
