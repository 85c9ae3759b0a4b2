//! Physics labels of a scenario (scene, target block), with the raw magnitudes behind them.

use serde::{Deserialize, Serialize};

use crate::ids::{SceneId, SceneKey};

/// Extraction directions relative to the table (design §2); cameras look towards +y.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum Direction {
    /// +z
    #[serde(rename = "UP")]
    Up,
    /// +y, away from the cameras
    #[serde(rename = "FW")]
    Fw,
    /// −y, towards the cameras
    #[serde(rename = "BK")]
    Bk,
    /// −x
    #[serde(rename = "LF")]
    Lf,
    /// +x
    #[serde(rename = "RT")]
    Rt,
}

impl Direction {
    /// The five directions in their canonical order.
    pub const ALL: [Direction; 5] = [
        Direction::Up,
        Direction::Fw,
        Direction::Bk,
        Direction::Lf,
        Direction::Rt,
    ];

    /// Unit vector in the world frame.
    pub fn unit(self) -> [f64; 3] {
        match self {
            Direction::Up => [0.0, 0.0, 1.0],
            Direction::Fw => [0.0, 1.0, 0.0],
            Direction::Bk => [0.0, -1.0, 0.0],
            Direction::Lf => [-1.0, 0.0, 0.0],
            Direction::Rt => [1.0, 0.0, 0.0],
        }
    }

    /// Upper-case short name (`UP`, `FW`, ...).
    pub fn as_str(self) -> &'static str {
        match self {
            Direction::Up => "UP",
            Direction::Fw => "FW",
            Direction::Bk => "BK",
            Direction::Lf => "LF",
            Direction::Rt => "RT",
        }
    }
}

/// The three friction settings of thesis §3.2.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Friction {
    /// Low friction (0.2 by default).
    Low,
    /// Medium friction (0.5 by default).
    Medium,
    /// High friction (0.8 by default).
    High,
}

/// The friction the binary direction labels assume known (thesis §4.2.2: "assuming a high
/// friction value"): the trainer's directions task, and the reports' direction plots.
pub const KNOWN_FRICTION: Friction = Friction::High;

impl Friction {
    /// The three settings in canonical order.
    pub const ALL: [Friction; 3] = [Friction::Low, Friction::Medium, Friction::High];

    /// Lower-case name.
    pub fn as_str(self) -> &'static str {
        match self {
            Friction::Low => "low",
            Friction::Medium => "medium",
            Friction::High => "high",
        }
    }
}

/// How "extract the target along a direction" is simulated: a named choice recorded in every
/// label record, shard and manifest, because the directional labels depend on it (docs/physics.md
/// measures each against the thesis and against MuJoCo).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize, Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum ExtractionModel {
    /// A gripper: the target's orientation held (spin damped), moved along the axis, free
    /// across it; gravity cancelled once it touches nothing. The model of every dataset written
    /// before the models were named ([`ExtractionModel::LEGACY`]).
    Gripper,
    /// A hook or string: only the motion along the axis is imposed; rotation and the other axes
    /// are free and gravity stays on, so the target may tip.
    Pull,
    /// The target driven as an infinite-mass body along the axis, as a V-REP script moving a
    /// shape would (the thesis' likely semantics). The default: its per-direction safe
    /// fractions come closest to the thesis' Table 4.2 (docs/physics.md).
    #[default]
    Kinematic,
}

impl ExtractionModel {
    /// The model of records, shards, manifests and stored job specs that do not name one:
    /// they were written before the models were named, with today's `gripper`.
    pub const LEGACY: ExtractionModel = ExtractionModel::Gripper;

    /// [`ExtractionModel::LEGACY`], for serde defaults.
    pub fn legacy() -> Self {
        Self::LEGACY
    }

    /// Every model, in canonical order.
    pub const ALL: [ExtractionModel; 3] = [
        ExtractionModel::Gripper,
        ExtractionModel::Pull,
        ExtractionModel::Kinematic,
    ];

    /// The name used in specs, records and metadata.
    pub fn as_str(self) -> &'static str {
        match self {
            ExtractionModel::Gripper => "gripper",
            ExtractionModel::Pull => "pull",
            ExtractionModel::Kinematic => "kinematic",
        }
    }

    /// Looks a model up by name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.as_str() == name)
    }
}

/// What the second physics engine (MuJoCo) said about a cross-checked scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CrossCheck {
    /// The referee engine and version (`mujoco 3.3.0`).
    pub engine: String,
    /// The referee's deletion label.
    pub agnostic_stable: bool,
    /// Its largest corner displacement of another block on deletion (m).
    pub agnostic_max_displacement_m: f64,
    /// Whether it agrees with the record's deletion label.
    pub agnostic_agrees: bool,
    /// The referee's directional outcomes, in the record's (direction, friction) order; empty
    /// when the record has none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub directions: Vec<CrossCheckOutcome>,
}

/// The referee's verdict on one (direction, friction).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CrossCheckOutcome {
    /// Direction pulled.
    pub direction: Direction,
    /// Friction setting.
    pub friction: Friction,
    /// The referee's label.
    pub safe: bool,
    /// Its largest final displacement of another block (m).
    pub max_displacement_m: f64,
    /// Whether it agrees with the record's label.
    pub agrees: bool,
    /// The referee's displacements under the friction-skew check (m; target's friction high,
    /// then low: `LabelConfig::friction_skew`), when it ran. Not carried in shards.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub skewed_displacement_m: Option<[f64; 2]>,
    /// Under the load-share rule, on a sideways pull: the largest share of a resting block's
    /// support the held target gives in the referee's physics, which decides its verdict as
    /// the labeller's does. Not carried in shards.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub load_share: Option<f64>,
}

impl CrossCheckOutcome {
    /// Whether the referee's verdict survives the friction-skew check (true when it did not run).
    pub fn skew_robust(&self, threshold_m: f64) -> bool {
        skew_robust(self.safe, self.skewed_displacement_m, threshold_m)
    }
}

/// Whether every skewed run gives `safe`'s verdict at `threshold_m`.
fn skew_robust(safe: bool, skewed: Option<[f64; 2]>, threshold_m: f64) -> bool {
    skewed.is_none_or(|d| d.iter().all(|&m| (m <= threshold_m) == safe))
}

/// Skill-agnostic label: what happens when the target is deleted (thesis §4.1.2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgnosticLabel {
    /// True when no other block moved beyond the thresholds.
    pub stable: bool,
    /// Largest displacement of any corner of any other block during the window (m).
    pub max_corner_displacement_m: f64,
    /// Largest change of any other block's linear velocity during the window (m/s).
    pub peak_dv_mps: f64,
    /// Indices of the blocks that moved beyond a threshold: the effect mask's ground truth.
    pub effect: Vec<u32>,
    /// The deciding magnitude lies within the borderline band of its threshold, or the
    /// referee engine disagrees: trainers may weight or drop the label.
    #[serde(default)]
    pub borderline: bool,
    /// Fraction of the ensemble's rollouts (perturbed, re-settled copies of the scene) in which
    /// deleting the target is stable; absent when no ensemble ran (`LabelConfig::ensemble`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub p_safe: Option<f64>,
}

/// Outcome of one extraction (direction × friction).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExtractionOutcome {
    /// Friction setting used.
    pub friction: Friction,
    /// Friction coefficient used.
    pub mu: f64,
    /// True when no other block's position changed beyond the threshold.
    pub safe: bool,
    /// Largest final displacement of any corner of any other block (m).
    pub max_displacement_m: f64,
    /// Indices of the blocks disturbed by the extraction.
    pub effect: Vec<u32>,
    /// The displacement lies within the borderline band of the threshold, the referee engine
    /// disagrees, or the friction-skew check flips the verdict.
    #[serde(default)]
    pub borderline: bool,
    /// Displacements under the friction-skew check (m; target's friction high, then low:
    /// `LabelConfig::friction_skew`), when it ran. Not carried in shards (their `borderline`
    /// is).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub skewed_displacement_m: Option<[f64; 2]>,
    /// Under the load-share rule (`LabelConfig::load_share_margin`), on a sideways pull: the
    /// largest share of any block resting on the held target of that block's support that the
    /// target carries (0 when nothing rests on it). Not carried in shards (their `safe`,
    /// `effect` and `borderline` are).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub load_share: Option<f64>,
    /// Fraction of the ensemble's rollouts in which this pull is safe; absent when no
    /// ensemble ran.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub p_safe: Option<f64>,
}

impl ExtractionOutcome {
    /// Whether the verdict survives the friction-skew check (true when it did not run).
    pub fn skew_robust(&self, threshold_m: f64) -> bool {
        skew_robust(self.safe, self.skewed_displacement_m, threshold_m)
    }
}

/// Skill-specific labels for one direction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DirectionLabel {
    /// Extraction direction.
    pub direction: Direction,
    /// One outcome per friction setting, in [`Friction::ALL`] order.
    pub outcomes: Vec<ExtractionOutcome>,
    /// Mean of the binary labels under a uniform friction prior (1 = safe), thesis eq. 3.8.
    pub continuous: f64,
}

/// Skill-specific labels for all five directions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkillLabels {
    /// One entry per direction, in [`Direction::ALL`] order.
    pub directions: Vec<DirectionLabel>,
}

impl SkillLabels {
    /// The label for one direction.
    pub fn get(&self, direction: Direction) -> Option<&DirectionLabel> {
        self.directions.iter().find(|d| d.direction == direction)
    }
}

/// All labels of one scenario: the unit the dataset is made of.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScenarioLabel {
    /// Scene the scenario belongs to.
    pub scene: SceneId,
    /// How the scene was generated.
    pub key: SceneKey,
    /// Name from the scene file, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Index of the target block in the scene's block list.
    pub target: u32,
    /// Number of blocks in the scene.
    pub num_blocks: u32,
    /// Skill-agnostic (deletion) label.
    pub agnostic: AgnosticLabel,
    /// Skill-specific labels, when computed for this scenario.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub skill: Option<SkillLabels>,
    /// The extraction model behind `skill` (recorded even when `skill` is absent); a record
    /// without one predates the named models ([`ExtractionModel::LEGACY`]).
    #[serde(default = "ExtractionModel::legacy")]
    pub extraction: ExtractionModel,
    /// The second engine's verdict, for cross-checked scenarios.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cross_check: Option<CrossCheck>,
}

/// Why a scene was not labelled. Rejected scenes are counted and reported, never dropped silently.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "reason", rename_all = "snake_case")]
pub enum RejectReason {
    /// Still moving when the settle time ran out.
    NotSettled {
        /// Largest linear speed at the end (m/s).
        max_speed_mps: f64,
        /// Largest angular speed at the end (rad/s).
        max_spin_radps: f64,
    },
    /// Settled, but far from the generated pose.
    Drifted {
        /// Largest corner displacement from the generated pose (m).
        max_drift_m: f64,
    },
    /// Clutter: every dropped block ended off the table or in motion.
    NoBlocks,
    /// The simulation produced non-finite or exploding values.
    PhysicsBlowUp,
}

impl RejectReason {
    /// Short name for tables.
    pub fn as_str(&self) -> &'static str {
        match self {
            RejectReason::NotSettled { .. } => "not_settled",
            RejectReason::Drifted { .. } => "drifted",
            RejectReason::NoBlocks => "no_blocks",
            RejectReason::PhysicsBlowUp => "physics_blow_up",
        }
    }
}
