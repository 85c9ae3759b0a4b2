//! The flags that set job-spec fields: each one writes the same `farm_plan::JobSpec` field a
//! TOML key does (on top of `--job FILE.toml` where given), and the spec is resolved once by
//! `JobSpec::resolve`. Shared by `farm label`, `render` and `generate`.

use std::path::PathBuf;

use clap::Args;

use farm_plan::config::SkillMode;
use farm_plan::spec::SceneSource;
use farm_plan::{GenSpec, JobSpec};
use farm_worker::scenes::explicit::load_scene_file;

use super::choices::ExtractionArg;
use super::InputError;

/// What errors name when the spec came from flags alone.
pub const COMMAND_LINE: &str = "<command line>";

/// Which scenes a command works on (a job file or a preset, with overrides, or a scene file)
/// and how they are labelled.
#[derive(Debug, Args)]
pub struct SceneArgs {
    /// A job spec (TOML) to start from; the flags below set its fields.
    #[arg(long, value_name = "JOB.toml", conflicts_with = "preset")]
    job: Option<PathBuf>,
    /// Preset to generate: smoke, demo or thesis (default demo, unless --scenes is given).
    #[arg(long, conflicts_with = "scenes")]
    preset: Option<String>,
    /// Use explicit scenes from a JSON scene file instead of generating them.
    #[arg(long, value_name = "FILE.json")]
    scenes: Option<PathBuf>,
    /// Job seed; every random draw derives from it and the scene's key (`seed`).
    #[arg(long)]
    seed: Option<u64>,
    /// Tower scenes per block count (`generation.tower.scenes_per_param`).
    #[arg(long, value_name = "N")]
    towers: Option<u32>,
    /// Clutter scenes per block count (`generation.clutter.scenes_per_param`).
    #[arg(long, value_name = "N")]
    clutter: Option<u32>,
    /// Jenga scenes per layer count (`generation.jenga.scenes_per_param`).
    #[arg(long, value_name = "N")]
    jenga: Option<u32>,
    /// σ of Jenga position jitter (m), the thesis' noise option
    /// (`generation.noise.jenga_position_jitter_m`).
    #[arg(long, value_name = "M")]
    jenga_jitter: Option<f64>,
    /// Relative σ of Clutter dimension jitter, the thesis' noise option
    /// (`generation.noise.clutter_size_jitter`).
    #[arg(long, value_name = "R")]
    clutter_size_jitter: Option<f64>,
    /// Also compute skill-specific labels, 5 directions × 3 frictions
    /// (`generation.label.extraction.skill_mode = "all"`).
    #[arg(long)]
    skill_specific: bool,
    /// With --skill-specific: only for scenarios whose deletion is stable, thesis §4.2.2
    /// (`skill_mode = "agnostic_stable"`).
    #[arg(long, requires = "skill_specific")]
    skill_stable_only: bool,
    /// Skill-specific labels only for scenes with ordinal below N per type and parameter
    /// (`generation.skill_scenes_per_param`; the thesis preset uses 50, i.e. 200 scenes per
    /// type; 0 = none).
    #[arg(long, value_name = "N")]
    skill_scenes_per_param: Option<u32>,
    /// How extractions are simulated (`labels.extraction`; docs/labels.md "Extraction models").
    #[arg(long, value_enum, value_name = "MODEL")]
    extraction: Option<ExtractionArg>,
    /// Cross-check every scenario of the first N scenes per type and parameter in MuJoCo
    /// physics; prints the agreement and marks disagreeing labels borderline
    /// (`labels.cross_check`).
    #[arg(long, value_name = "N")]
    cross_check: Option<u32>,
    /// Run every extraction twice more with the target's friction skewed by ±D against the
    /// rest's ∓D, and mark a label whose verdict changes borderline (`labels.friction_skew`;
    /// docs/labels.md "The friction-skew check"); e.g. 0.05.
    #[arg(long, value_name = "D")]
    friction_skew: Option<f64>,
    /// Perturbed rollouts per scene behind each label's p_safe (`labels.ensemble.rollouts`;
    /// every preset has 12, 0 turns the ensemble off; docs/labels.md "P(safe)").
    #[arg(long, value_name = "K")]
    rollouts: Option<u32>,
    /// The load-share rule's margin (`labels.load_share_margin`; `kinematic` only, 0.3 unless
    /// set, 0 turns it off; docs/labels.md "The load-share rule").
    #[arg(long, value_name = "M")]
    load_share_margin: Option<f64>,
    /// Turn Rapier's contact recycling back on, as generator versions ≤ 2 labelled
    /// (`generation.physics.contact_recycling`; docs/physics.md "Contact recycling").
    #[arg(long)]
    contact_recycling: bool,
}

impl SceneArgs {
    /// Whether explicit scenes were given.
    pub fn has_scene_file(&self) -> bool {
        self.scenes.is_some()
    }

    /// What errors name: the job file, or the command line.
    pub fn shown(&self) -> String {
        self.job
            .as_ref()
            .map_or_else(|| COMMAND_LINE.to_string(), |p| p.display().to_string())
    }

    /// [`SceneArgs::job_spec`] for a command that runs a whole job of generated scenes
    /// (`farm generate`, `farm local`): a scene file is refused, naming the flag.
    pub fn generated_job_spec(&self, command: &str) -> anyhow::Result<JobSpec> {
        if self.has_scene_file() {
            return Err(InputError(format!(
                "farm {command} builds generated scenes; --scenes is for farm label / render"
            ))
            .into());
        }
        self.job_spec()
    }

    /// The job spec these flags write (over `--job` when given). Nothing is resolved here.
    pub fn job_spec(&self) -> anyhow::Result<JobSpec> {
        let mut spec = match &self.job {
            Some(path) => JobSpec::read(path)?,
            None => JobSpec::for_preset(match (&self.preset, &self.scenes) {
                (Some(name), _) => name,
                (None, Some(_)) => "smoke",
                (None, None) => farm_plan::job_spec::DEFAULT_PRESET,
            }),
        };
        if self.seed.is_some() {
            spec.seed = self.seed;
        }
        for (kind, n) in [
            ("tower", self.towers),
            ("clutter", self.clutter),
            ("jenga", self.jenga),
        ] {
            if let Some(n) = n {
                spec.set_generation(&[kind, "scenes_per_param"], i64::from(n));
            }
        }
        for (key, v) in [
            ("jenga_position_jitter_m", self.jenga_jitter),
            ("clutter_size_jitter", self.clutter_size_jitter),
        ] {
            if let Some(v) = v {
                spec.set_generation(&["noise", key], v);
            }
        }
        if self.skill_specific {
            let mode = match self.skill_stable_only {
                false => SkillMode::All,
                true => SkillMode::AgnosticStable,
            };
            spec.set_generation(&["label", "extraction", "skill_mode"], mode.as_str());
        }
        if let Some(n) = self.skill_scenes_per_param {
            spec.set_generation(&["skill_scenes_per_param"], i64::from(n));
        }
        if self.contact_recycling {
            spec.set_generation(&["physics", "contact_recycling"], true);
        }

        let labels = &mut spec.labels;
        if let Some(m) = self.extraction {
            labels.extraction = Some(farm_schemas::ExtractionModel::from(m).as_str().to_string());
        }
        if self.cross_check.is_some() {
            labels.cross_check = self.cross_check;
        }
        if self.friction_skew.is_some() {
            labels.friction_skew = self.friction_skew;
        }
        if self.load_share_margin.is_some() {
            labels.load_share_margin = self.load_share_margin;
        }
        if let Some(k) = self.rollouts {
            labels.set_ensemble("rollouts", i64::from(k));
        }
        Ok(spec)
    }

    /// The resolved generation spec and the scenes it (or the scene file) lists.
    pub fn resolve(&self) -> anyhow::Result<(GenSpec, Vec<SceneSource>)> {
        self.resolve_with(&self.job_spec()?)
    }

    /// [`SceneArgs::resolve`] of a spec these flags wrote ([`SceneArgs::job_spec`]) and the
    /// caller's own flags then set further.
    pub fn resolve_with(&self, job: &JobSpec) -> anyhow::Result<(GenSpec, Vec<SceneSource>)> {
        let spec = job.resolve_generation(&self.shown())?;
        let sources = match &self.scenes {
            Some(path) => {
                if self.towers.is_some() || self.clutter.is_some() || self.jenga.is_some() {
                    return Err(InputError(
                        "--towers/--clutter/--jenga count generated scenes; they cannot be used with --scenes".into(),
                    )
                    .into());
                }
                load_scene_file(path, 0)?
                    .into_iter()
                    .map(SceneSource::Explicit)
                    .collect()
            }
            None => spec.scenes(),
        };
        Ok((spec, sources))
    }
}
