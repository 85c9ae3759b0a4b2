//! What a labelling job asks for: which scenes (generated or explicit), noise options, physics
//! and label settings; and the `smoke`, `demo` and `thesis` presets.

use serde::{Deserialize, Serialize};

use farm_schemas::{Scene, SceneId, SceneKey, SceneKind};

use crate::config::{LabelConfig, PhysicsConfig};
use crate::error::{PlanError, Result};

/// How many scenes of one kind: `scenes_per_param` for each block count / layer count.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KindSpec {
    /// Block counts (Tower, Clutter) or layer counts (Jenga).
    pub params: Vec<u32>,
    /// Scenes generated per parameter value.
    pub scenes_per_param: u32,
}

impl KindSpec {
    fn new(params: std::ops::RangeInclusive<u32>, scenes_per_param: u32) -> Self {
        KindSpec {
            params: params.collect(),
            scenes_per_param,
        }
    }
}

/// The thesis' noise options (§4.1.2), off by default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct NoiseConfig {
    /// σ of Jenga block position jitter along the block (m); across it, jitter stays inside the gap.
    pub jenga_position_jitter_m: f64,
    /// Relative σ of Clutter block dimension jitter (0.05 = 5 %).
    pub clutter_size_jitter: f64,
}

/// A labelling job over generated scenes: the resolved generation part of a job spec
/// (`job_spec::JobSpec::resolve_generation`); every field is written when serialized, and an
/// older version's is upgraded before it is read (`versions`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GenSpec {
    /// Job seed: every random draw derives from it and the scene key.
    pub seed: u64,
    /// Tower scenes.
    pub tower: KindSpec,
    /// Clutter scenes.
    pub clutter: KindSpec,
    /// Jenga scenes.
    pub jenga: KindSpec,
    /// Noise options.
    pub noise: NoiseConfig,
    /// With skill-specific labels on, only scenes whose ordinal is below this get them
    /// (the thesis used a 200-scene subset per type: 50 per height); `None` = every scene.
    #[serde(default)]
    pub skill_scenes_per_param: Option<u32>,
    /// Physics settings.
    pub physics: PhysicsConfig,
    /// Label settings.
    pub label: LabelConfig,
}

/// The named presets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Preset {
    /// A handful of scenes of each kind, for tests.
    Smoke,
    /// A small but real run of every kind (a minute on two cores).
    Demo,
    /// The thesis' scale: 500 scenes per block count / height.
    Thesis,
}

impl Preset {
    /// Every preset name.
    pub const NAMES: [&'static str; 3] = ["smoke", "demo", "thesis"];

    /// Looks a preset up by name.
    pub fn from_name(name: &str) -> Result<Self> {
        match name {
            "smoke" => Ok(Preset::Smoke),
            "demo" => Ok(Preset::Demo),
            "thesis" => Ok(Preset::Thesis),
            other => Err(PlanError::config(
                "preset",
                format!(
                    "unknown preset `{other}`; expected one of: {}",
                    Self::NAMES.join(", ")
                ),
            )),
        }
    }

    /// The preset's job spec.
    pub fn spec(self) -> GenSpec {
        let (t, c, j, skill) = match self {
            Preset::Smoke => (2, 2, 1, None),
            Preset::Demo => (5, 5, 3, None),
            Preset::Thesis => (500, 500, 500, Some(50)),
        };
        let mut spec = GenSpec {
            seed: 0,
            tower: KindSpec::new(1..=4, t),
            clutter: KindSpec::new(2..=5, c),
            jenga: KindSpec::new(5..=8, j),
            noise: NoiseConfig::default(),
            skill_scenes_per_param: skill,
            physics: PhysicsConfig::default(),
            label: LabelConfig::default(),
        };
        // Every dataset carries `p_safe`: screened, the ensemble is cheap enough to be on
        // (docs/benchmarks.md "The label ensemble").
        spec.label.ensemble.rollouts = crate::config::DEFAULT_ROLLOUTS;
        if self == Preset::Thesis {
            // §4.1.2: directional labels on a 200-scene subset per type; §4.2.2 trains the
            // direction models on scenarios whose deletion is stable, so only those get them.
            spec.label.extraction.skill_mode = crate::config::SkillMode::AgnosticStable;
        }
        if self == Preset::Smoke {
            spec.tower.params = vec![2, 3];
            spec.clutter.params = vec![3];
            spec.jenga.params = vec![5];
        }
        spec
    }
}

/// Where one scene of a job comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum SceneSource {
    /// Generated from the job seed and this key.
    Generated(SceneId, SceneKey),
    /// Given explicitly.
    Explicit(Scene),
}

impl SceneSource {
    /// The scene's id in the job.
    pub fn id(&self) -> SceneId {
        match self {
            SceneSource::Generated(id, _) => *id,
            SceneSource::Explicit(s) => s.id,
        }
    }

    /// The scene's key.
    pub fn key(&self) -> SceneKey {
        match self {
            SceneSource::Generated(_, k) => *k,
            SceneSource::Explicit(s) => s.key,
        }
    }
}

impl GenSpec {
    /// Resolves the settings whose 0 stands for another one: a deletion's step of 0 (a spec's
    /// way to say "the physics step", and what every version before 8 labelled with) becomes
    /// `physics.dt_s`. Done once, when a spec is resolved or read back, so the labeller reads
    /// one value.
    pub fn resolve_steps(&mut self) {
        if self.label.deletion.step_s == 0.0 {
            self.label.deletion.step_s = self.physics.dt_s;
        }
    }

    /// Checks every field; errors name the field.
    pub fn validate(&self) -> Result<()> {
        self.physics.validate()?;
        self.label.validate()?;
        let limits = [
            ("tower", &self.tower, 1, 12),
            ("clutter", &self.clutter, 1, 12),
            ("jenga", &self.jenga, 1, 24),
        ];
        for (name, kind, lo, hi) in limits {
            for (i, p) in kind.params.iter().enumerate() {
                if !(lo..=hi).contains(p) {
                    return Err(PlanError::config(
                        &format!("{name}.params[{i}]"),
                        format!("expected {lo}..={hi}, got {p}"),
                    ));
                }
            }
        }
        let n = &self.noise;
        if !n.jenga_position_jitter_m.is_finite()
            || !(0.0..=0.01).contains(&n.jenga_position_jitter_m)
        {
            return Err(PlanError::config(
                "noise.jenga_position_jitter_m",
                "expected 0..=0.01 m",
            ));
        }
        if !n.clutter_size_jitter.is_finite() || !(0.0..=0.2).contains(&n.clutter_size_jitter) {
            return Err(PlanError::config(
                "noise.clutter_size_jitter",
                "expected 0..=0.2 (relative)",
            ));
        }
        Ok(())
    }

    /// How many scenes [`GenSpec::scenes`] lists, without listing them (saturating: a spec
    /// that asks for more than `u64::MAX` scenes says `u64::MAX`).
    pub fn scene_count(&self) -> u64 {
        [&self.tower, &self.clutter, &self.jenga]
            .iter()
            .map(|k| (k.params.len() as u64).saturating_mul(u64::from(k.scenes_per_param)))
            .fold(0u64, u64::saturating_add)
    }

    /// The job's scenes in order: towers by height, then clutter, then Jenga.
    pub fn scenes(&self) -> Vec<SceneSource> {
        let mut out = Vec::new();
        for (kind, spec) in [
            (SceneKind::Tower, &self.tower),
            (SceneKind::Clutter, &self.clutter),
            (SceneKind::Jenga, &self.jenga),
        ] {
            for &param in &spec.params {
                for ordinal in 0..spec.scenes_per_param {
                    let id = SceneId(out.len() as u64);
                    out.push(SceneSource::Generated(
                        id,
                        SceneKey {
                            kind,
                            param,
                            ordinal,
                        },
                    ));
                }
            }
        }
        out
    }

    /// Whether scenes with this key get skill-specific labels (when they are on at all).
    pub fn skill_selected(&self, key: SceneKey) -> bool {
        self.skill_scenes_per_param.is_none_or(|n| key.ordinal < n)
    }

    /// Whether a scene's scenarios are cross-checked in MuJoCo physics.
    pub fn cross_check_selected(&self, key: SceneKey) -> bool {
        self.label.cross_check_selected(key)
    }
}
