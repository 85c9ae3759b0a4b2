//! `farm label`: generate (or read) scenes, label them, write JSON Lines and a summary.

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use farm_dataset::AtomicFile;
use indicatif::{ProgressBar, ProgressStyle};

use farm_worker::scenes::explicit::load_scene_file;
use farm_worker::spec::SceneSource;
use farm_worker::{run_scenes, GenSpec, Preset, SceneOutcome, SkillMode, Summary};

use super::choices::ExtractionArg;
use super::InputError;

/// Which scenes a command works on: a preset (with overrides) or a scene file.
#[derive(Debug, Args)]
pub struct SceneArgs {
    /// Preset to generate: smoke, demo or thesis (default demo, unless --scenes is given).
    #[arg(long, conflicts_with = "scenes")]
    preset: Option<String>,
    /// Use explicit scenes from a JSON scene file instead of generating them.
    #[arg(long, value_name = "FILE.json")]
    scenes: Option<PathBuf>,
    /// Job seed; every random draw derives from it and the scene's key.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Tower scenes per block count (overrides the preset).
    #[arg(long, value_name = "N")]
    towers: Option<u32>,
    /// Clutter scenes per block count (overrides the preset).
    #[arg(long, value_name = "N")]
    clutter: Option<u32>,
    /// Jenga scenes per layer count (overrides the preset).
    #[arg(long, value_name = "N")]
    jenga: Option<u32>,
    /// σ of Jenga position jitter (m), the thesis' noise option.
    #[arg(long, value_name = "M")]
    jenga_jitter: Option<f64>,
    /// Relative σ of Clutter dimension jitter, the thesis' noise option.
    #[arg(long, value_name = "R")]
    clutter_size_jitter: Option<f64>,
}

/// Arguments of `farm label`.
#[derive(Debug, Args)]
pub struct LabelArgs {
    #[command(flatten)]
    scene: SceneArgs,
    /// Also compute skill-specific labels (5 directions × 3 frictions).
    #[arg(long)]
    skill_specific: bool,
    /// With --skill-specific: only for scenarios whose deletion is stable (thesis §4.2.2).
    #[arg(long, requires = "skill_specific")]
    skill_stable_only: bool,
    /// With --skill-specific: only scenes with ordinal below N per type and parameter
    /// (the thesis preset uses 50, i.e. 200 scenes per type); `0` means every scene.
    #[arg(long, value_name = "N", requires = "skill_specific")]
    skill_scenes_per_param: Option<u32>,
    /// How extractions are simulated (docs/physics.md "Extraction models").
    #[arg(long, value_enum, value_name = "MODEL")]
    extraction: Option<ExtractionArg>,
    /// Cross-check every scenario of the first N scenes per type and parameter in MuJoCo
    /// physics; prints the agreement and marks disagreeing labels borderline.
    #[arg(long, value_name = "N")]
    cross_check: Option<u32>,
    /// Run every extraction twice more with the target's friction skewed by ±D against the
    /// rest's ∓D (in both engines when cross-checking), and mark a label whose verdict changes
    /// borderline (docs/physics.md "Friction-skew check"); e.g. 0.05.
    #[arg(long, value_name = "D")]
    friction_skew: Option<f64>,
    /// The load-share rule (`kinematic` only, on at 0.15 unless set; 0 turns it off): a
    /// sideways pull is unsafe when the held target carries at least ½ − M of the support of a
    /// block resting on it, whatever that block's displacement (docs/physics.md "Rules on the
    /// load share").
    #[arg(long, value_name = "M")]
    load_share_margin: Option<f64>,
    /// Turn Rapier's contact recycling back on, as generator versions ≤ 2 labelled (contact
    /// points up to 50 mm stale; docs/physics.md "Contact recycling"): to compare with or
    /// reproduce labels made before it was turned off.
    #[arg(long)]
    contact_recycling: bool,
    /// Write one JSON record per scenario here (written whole, then renamed into place).
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Write the summary as JSON here.
    #[arg(long, value_name = "FILE")]
    summary: Option<PathBuf>,
    /// Labelling threads (default: all cores).
    #[arg(long, value_name = "N")]
    threads: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

impl SceneArgs {
    /// Whether explicit scenes were given.
    pub fn has_scene_file(&self) -> bool {
        self.scenes.is_some()
    }
}

/// Builds the job spec and its scenes from the scene-selection arguments.
pub fn build_spec(args: &SceneArgs) -> anyhow::Result<(GenSpec, Vec<SceneSource>)> {
    let preset = match (&args.preset, &args.scenes) {
        (Some(name), _) => Preset::from_name(name)?,
        (None, Some(_)) => Preset::Smoke,
        (None, None) => Preset::Demo,
    };
    let mut spec = preset.spec();
    spec.seed = args.seed;
    if let Some(n) = args.towers {
        spec.tower.scenes_per_param = n;
    }
    if let Some(n) = args.clutter {
        spec.clutter.scenes_per_param = n;
    }
    if let Some(n) = args.jenga {
        spec.jenga.scenes_per_param = n;
    }
    if let Some(j) = args.jenga_jitter {
        spec.noise.jenga_position_jitter_m = j;
    }
    if let Some(j) = args.clutter_size_jitter {
        spec.noise.clutter_size_jitter = j;
    }
    spec.validate()?;
    let sources = match &args.scenes {
        Some(path) => {
            if args.towers.is_some() || args.clutter.is_some() || args.jenga.is_some() {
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

/// Runs `farm label`.
pub fn run(args: LabelArgs) -> anyhow::Result<()> {
    let (mut spec, sources) = build_spec(&args.scene)?;
    if let Some(n) = args.skill_scenes_per_param {
        spec.skill_scenes_per_param = (n > 0).then_some(n);
    }
    // The preset's choice (the thesis preset computes them) unless asked for explicitly.
    spec.label.skill_mode = match (args.skill_specific, args.skill_stable_only) {
        (false, _) => spec.label.skill_mode,
        (true, false) => SkillMode::All,
        (true, true) => SkillMode::AgnosticStable,
    };
    if let Some(m) = args.extraction {
        spec.label.set_extraction(m.into());
    }
    if let Some(n) = args.cross_check {
        spec.label.cross_check_scenes_per_param = n;
    }
    if let Some(d) = args.friction_skew {
        spec.label.friction_skew = d;
    }
    if let Some(m) = args.load_share_margin {
        spec.label.load_share_margin = m;
    }
    if args.contact_recycling {
        spec.physics.contact_recycling = true;
    }
    spec.validate()?;
    let threads = args
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);

    // Records go to a temporary file beside the target and are renamed into place only when
    // the run succeeds: a failed or interrupted run never leaves a half file under the name.
    let mut writer = match &args.out {
        Some(path) => Some(
            AtomicFile::create(path).with_context(|| format!("cannot write {}", path.display()))?,
        ),
        None => None,
    };
    let bar = if args.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(sources.len() as u64)
    };
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} scenes {per_sec} eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let started = Instant::now();
    let mut summary = Summary::default();
    run_scenes(&spec, &sources, threads, |outcome| -> anyhow::Result<()> {
        summary.add_with(&outcome, &spec.label);
        if let Some(w) = writer.as_mut() {
            if let SceneOutcome::Labelled { scenarios, .. } = &outcome {
                for s in scenarios {
                    serde_json::to_writer(&mut *w, s)?;
                    w.write_all(b"\n")?;
                }
            }
        }
        if let SceneOutcome::Rejected { id, key, reason } = &outcome {
            tracing::info!(scene = id.0, kind = %key.kind, param = key.param, ordinal = key.ordinal, reason = ?reason, "scene rejected");
        }
        bar.inc(1);
        Ok(())
    })?;
    bar.finish_and_clear();
    summary.elapsed_s = started.elapsed().as_secs_f64();
    if let Some(w) = writer {
        let shown = w.dest().display().to_string();
        w.commit()
            .with_context(|| format!("cannot write {shown}"))?;
    }
    if let Some(path) = &args.summary {
        let text = serde_json::to_string_pretty(&summary)?;
        farm_dataset::atomic::write(path, text.as_bytes())
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    print!("{}", summary.table());
    if let Some(path) = &args.out {
        println!("labels: {}", path.display());
    }
    Ok(())
}
