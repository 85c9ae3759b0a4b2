//! A training run as data, defined once for [`crate::train`], [`crate::eval`] and
//! [`crate::run_dir`]: the view mode, the run's settings ([`TrainConfig`]), what `config.json`
//! records ([`RunInfo`]), one row of `metrics.csv` ([`EpochRow`]), the model-selection figure
//! and how a run opens a split of its dataset.

use std::path::{Path, PathBuf};

use candle_nn::{AdamW, Optimizer, ParamsAdamW, VarMap};

use farm_dataset::Location;
use serde::{Deserialize, Serialize};

use crate::error::{Result, TrainerError};
use crate::loader::{Loader, LoaderConfig};
use crate::metrics::Report;
use crate::model::{ModelConfig, TargetKind, Task, Variant};

/// How views reach the network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ViewMode {
    /// MVCNN: every view of a scenario at once, max-pooled.
    Multi,
    /// One view at a time (the thesis' single-view models, trained on every view).
    Single,
}

/// Which network a run trains.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Head {
    /// The MVCNN's classification or continuous head ([`crate::train`]), for `task`.
    #[default]
    Mvcnn,
    /// The effect-mask head ([`crate::effect_run`]): per view, which pixels move when the
    /// target is deleted, so its `task` is always [`Task::Agnostic`].
    EffectMask,
}

impl Head {
    fn is_mvcnn(&self) -> bool {
        *self == Head::Mvcnn
    }
}

/// A training run's settings, the same for every head ([`Head`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// Dataset root (holds `manifest.json`): a directory or an `s3://` / `gs://` prefix.
    pub data: Location,
    /// Run directory (created).
    pub out: PathBuf,
    /// Which network. Left out of `config.json` for the MVCNN, as runs from before the field.
    #[serde(default, skip_serializing_if = "Head::is_mvcnn")]
    pub head: Head,
    /// What to learn.
    pub task: Task,
    /// Network size.
    pub variant: Variant,
    /// Multi- or single-view.
    pub views: ViewMode,
    /// Most epochs (80 in the thesis).
    pub epochs: u32,
    /// Stop after this much training time (minutes), evaluating the partial epoch.
    pub minutes: Option<f64>,
    /// Scenarios per step (32 in the thesis).
    pub batch: usize,
    /// Adam learning rate (1e-4 in the thesis).
    pub lr: f64,
    /// Seed of the weights and of the shuffle.
    pub seed: u64,
    /// Shuffle window (scenarios).
    pub buffer: u64,
    /// Fraction of the run (of `minutes` when set, else of `epochs`) at the end over which the
    /// learning rate falls linearly to 2 % of `lr`; 0 keeps it constant, as the thesis did.
    #[serde(default)]
    pub decay: f64,
    /// Leave out of training the scenarios whose labels for the task are borderline
    /// ([`crate::batch::borderline`]); validation and evaluation still score every scenario,
    /// so runs with and without it compare on the same splits.
    #[serde(default)]
    pub drop_borderline: bool,
    /// What the outputs learn: the nominal labels or their `p_safe` ([`TargetKind`]). Left
    /// out of `config.json` for nominal runs, as runs from before the field did; both read
    /// back as nominal.
    #[serde(default, skip_serializing_if = "TargetKind::is_nominal")]
    pub target: TargetKind,
    /// Train on this fraction of the training split's scenes (a data-size curve): a scene is
    /// kept when a uniform draw from its id alone falls under it, so a smaller fraction's
    /// scenes are a subset of a larger one's, the same for every seed. Validation and
    /// evaluation score everything. Left out of `config.json` at 1, as before the field.
    #[serde(default = "all_scenes", skip_serializing_if = "is_all_scenes")]
    pub scene_fraction: f64,
    /// Train and validate on scenes of these sizes only (block count for Tower and Clutter,
    /// layer count for Jenga; empty: every size): the thesis' Table 5.7 trains on some sizes
    /// and tests on another. Left out of `config.json` when empty, as before the field.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub only_sizes: Vec<u32>,
    /// Decoded shards each of the training and validation splits keeps in memory across
    /// epochs, MiB (0: read every epoch from the shards; [`LoaderConfig::cache_mib`]). Left
    /// out of `config.json` at its default, as before the field.
    #[serde(
        default = "default_cache_mib",
        skip_serializing_if = "is_default_cache_mib"
    )]
    pub cache_mib: u64,
}

/// [`TrainConfig::cache_mib`] by default: a 64 px, 3-view scenario decodes to ≈ 98 KB, so
/// about 10 000 of them, the training split of the largest committed suites at that size.
pub const DEFAULT_CACHE_MIB: u64 = 1024;

fn default_cache_mib() -> u64 {
    DEFAULT_CACHE_MIB
}

fn is_default_cache_mib(m: &u64) -> bool {
    *m == DEFAULT_CACHE_MIB
}

fn all_scenes() -> f64 {
    1.0
}

fn is_all_scenes(f: &f64) -> bool {
    *f >= 1.0
}

/// Salt of the draw behind [`TrainConfig::scene_fraction`], so it is independent of every
/// other draw made from a scene id.
const SCENE_FRACTION_SALT: u64 = 0x5ce9_e5fa_c710_0001;

impl TrainConfig {
    /// Whether training and validation keep a scene of size `param` under
    /// [`TrainConfig::only_sizes`].
    pub fn keeps_size(&self, param: u32) -> bool {
        self.only_sizes.is_empty() || self.only_sizes.contains(&param)
    }

    /// Whether training keeps `scene` under [`TrainConfig::scene_fraction`].
    pub fn keeps_scene(&self, scene: farm_schemas::SceneId) -> bool {
        self.scene_fraction >= 1.0
            || farm_schemas::rng::Stream::from_words(&[SCENE_FRACTION_SALT, scene.0]).uniform()
                < self.scene_fraction
    }
}

impl TrainConfig {
    /// Thesis defaults (§4.2.1) for a dataset and run directory.
    pub fn new(data: Location, out: PathBuf, task: Task) -> Self {
        TrainConfig {
            data,
            out,
            head: Head::Mvcnn,
            task,
            variant: Variant::Small,
            views: ViewMode::Multi,
            epochs: 80,
            minutes: None,
            batch: 32,
            lr: 1e-4,
            seed: 0,
            buffer: 2048,
            decay: 0.0,
            drop_borderline: false,
            target: TargetKind::Nominal,
            scene_fraction: 1.0,
            only_sizes: Vec::new(),
            cache_mib: DEFAULT_CACHE_MIB,
        }
    }

    /// One of the run's splits, read with its shuffle window and cache.
    pub fn open(&self, split: &str) -> Result<Loader> {
        open_cached(&self.data, split, self.seed, self.buffer, self.cache_mib)
    }

    /// The run's epochs, budget and learning-rate schedule ([`crate::fit::Schedule`]).
    pub fn schedule(&self) -> crate::fit::Schedule {
        crate::fit::Schedule {
            epochs: self.epochs,
            minutes: self.minutes,
            lr: self.lr,
            decay: self.decay,
        }
    }

    /// The learning rate at progress `p` ∈ [0, 1] of the run ([`crate::fit::Schedule::lr_at`]).
    pub fn lr_at(&self, p: f64) -> f64 {
        self.schedule().lr_at(p)
    }

    /// The thesis' settings for the effect-mask head on a dataset (its task is the deletion's).
    pub fn effect_mask(data: Location, out: PathBuf) -> Self {
        TrainConfig {
            head: Head::EffectMask,
            ..TrainConfig::new(data, out, Task::Agnostic)
        }
    }

    /// Refuses settings a run cannot use (names the field).
    pub(crate) fn validate(&self) -> Result<()> {
        if self.head == Head::EffectMask {
            // The effect head has one network, sees one view at a time and learns masks: the
            // MVCNN's choices would be silently ignored, so they are refused instead.
            let refuse = |field: &str, what: &str| Err(TrainerError::config(field, what));
            if self.task != Task::Agnostic {
                return refuse(
                    "task",
                    "the effect-mask head learns the deletion's (agnostic) masks",
                );
            }
            if self.variant != Variant::Small {
                return refuse(
                    "variant",
                    "the effect-mask head has one network (`--model small`, the default)",
                );
            }
            if self.views != ViewMode::Multi {
                return refuse(
                    "views",
                    "the effect-mask head scores every view on its own (`--views multi`, the default)",
                );
            }
            if !self.target.is_nominal() {
                return refuse(
                    "target",
                    "the effect-mask head learns masks, not a safety label; p_safe targets are for the MVCNN's agnostic and directions tasks",
                );
            }
        }
        if self.batch == 0 || self.batch > 4096 {
            return Err(TrainerError::config("batch", "expected 1..=4096 scenarios"));
        }
        if !(self.lr.is_finite() && self.lr > 0.0 && self.lr < 1.0) {
            return Err(TrainerError::config(
                "lr",
                "expected a learning rate in (0, 1)",
            ));
        }
        if !(self.decay.is_finite() && (0.0..=1.0).contains(&self.decay)) {
            return Err(TrainerError::config(
                "decay",
                "expected a fraction in [0, 1]",
            ));
        }
        self.target.check(self.task)?;
        if !(self.scene_fraction > 0.0 && self.scene_fraction <= 1.0) {
            return Err(TrainerError::config(
                "scene_fraction",
                "expected a fraction in (0, 1]",
            ));
        }
        if self.epochs == 0 {
            return Err(TrainerError::config("epochs", "expected at least 1"));
        }
        if let Some(m) = self.minutes {
            if !(m.is_finite() && m > 0.0) {
                return Err(TrainerError::config(
                    "minutes",
                    "expected a positive number",
                ));
            }
        }
        Ok(())
    }
}

/// What a run writes beside its weights (`config.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunInfo {
    /// How it was trained.
    pub train: TrainConfig,
    /// How to rebuild the network.
    pub model: ModelConfig,
    /// Epoch of `model.safetensors`.
    pub best_epoch: u32,
    /// Its validation figures.
    pub best_val: Option<Report>,
    /// Training time (s), evaluation excluded.
    pub train_seconds: f64,
    /// For a directional task, the extraction model of the labels it learned (the dataset
    /// manifest's): a model is only comparable with runs on the same model's labels.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub extraction_model: Option<String>,
}

/// One row of `metrics.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochRow {
    /// 1-based epoch.
    pub epoch: u32,
    /// Scenarios trained on this epoch (fewer when the time limit cut it).
    pub scenarios: u64,
    /// Mean training loss.
    pub train_loss: f64,
    /// Mean validation loss.
    pub val_loss: f64,
    /// Validation figures.
    pub val: Report,
    /// Training time so far (s).
    pub elapsed_s: f64,
}

/// Better-is-which for the task's model selection figure.
pub fn selection_score(task: Task, r: &Report) -> f64 {
    match task {
        Task::Agnostic => r.mean_f1,
        Task::Directions => -r.hamming,
        Task::DirectionsContinuous => -r.mse,
    }
}

/// Opens a split for reading in a run.
pub fn open_split(data: &Location, split: &str, seed: u64, buffer: u64) -> Result<Loader> {
    open_cached(data, split, seed, buffer, 0)
}

fn open_cached(
    data: &Location,
    split: &str,
    seed: u64,
    buffer: u64,
    cache_mib: u64,
) -> Result<Loader> {
    Loader::open_at(
        data,
        LoaderConfig {
            split: split.into(),
            seed,
            buffer,
            // Shards of a window load on every core: the first window of a run is decoded
            // whole before its first sample, with the step idle.
            threads: std::thread::available_parallelism().map_or(1, |n| n.get().min(4)),
            cache_mib,
            ..LoaderConfig::default()
        },
    )
}

/// Adam as in the thesis (no decoupled weight decay) over every variable of `vars`; both the
/// MVCNN and the effect-mask head train with it.
pub(crate) fn adam(vars: &VarMap, lr: f64) -> Result<AdamW> {
    Ok(AdamW::new(
        vars.all_vars(),
        ParamsAdamW {
            lr,
            weight_decay: 0.0,
            ..ParamsAdamW::default()
        },
    )?)
}

/// Writes a checkpoint atomically: a crash leaves the previous one whole.
pub(crate) fn save_vars(vars: &VarMap, path: &Path) -> Result<()> {
    farm_dataset::atomic::write_via(path, |tmp| vars.save(tmp).map_err(std::io::Error::other))
        .map_err(|e| TrainerError::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_learning_rate_holds_then_falls_linearly_to_two_percent() {
        let mut c = TrainConfig::new(Location::Local("d".into()), "o".into(), Task::Agnostic);
        c.lr = 1e-3;
        assert_eq!(c.lr_at(0.0), 1e-3);
        assert_eq!(c.lr_at(1.0), 1e-3, "no decay by default (the thesis)");
        c.decay = 0.25;
        assert_eq!(c.lr_at(0.75), 1e-3);
        assert!((c.lr_at(0.875) - 1e-3 * (0.02 + 0.98 * 0.5)).abs() < 1e-12);
        assert!((c.lr_at(1.0) - 2e-5).abs() < 1e-12);
        assert!(
            (c.lr_at(1.5) - 2e-5).abs() < 1e-12,
            "past the budget it stays at the floor"
        );
        c.decay = 1.5;
        assert!(
            matches!(c.validate(), Err(TrainerError::Config { field, .. }) if field == "decay")
        );
    }
    #[test]
    fn the_target_kind_is_recorded_for_p_safe_runs_and_absent_means_nominal() {
        let mut c = TrainConfig::new(Location::Local("d".into()), "o".into(), Task::Agnostic);
        let nominal = serde_json::to_value(&c).unwrap();
        assert!(
            nominal.get("target").is_none(),
            "a nominal run's config.json is what it was before the field: {nominal}"
        );
        let back: TrainConfig = serde_json::from_value(nominal).unwrap();
        assert_eq!(back.target, TargetKind::Nominal);
        c.target = TargetKind::PSafe;
        let soft = serde_json::to_value(&c).unwrap();
        assert_eq!(soft["target"], "p_safe");
        let back: TrainConfig = serde_json::from_value(soft).unwrap();
        assert_eq!(back.target, TargetKind::PSafe);
        assert!(c.validate().is_ok());
        c.task = Task::DirectionsContinuous;
        assert!(
            matches!(c.validate(), Err(TrainerError::Config { field, .. }) if field == "target")
        );
    }

    #[test]
    fn a_scene_fraction_keeps_nested_subsets_of_about_that_size() {
        let mut c = TrainConfig::new(Location::Local("d".into()), "o".into(), Task::Agnostic);
        let ids: Vec<farm_schemas::SceneId> = (0..4000).map(farm_schemas::SceneId).collect();
        assert!(
            ids.iter().all(|&i| c.keeps_scene(i)),
            "1.0 keeps everything"
        );
        assert!(serde_json::to_value(&c)
            .unwrap()
            .get("scene_fraction")
            .is_none());
        let kept = |c: &TrainConfig| -> Vec<u64> {
            ids.iter()
                .filter(|&&i| c.keeps_scene(i))
                .map(|i| i.0)
                .collect()
        };
        c.scene_fraction = 0.5;
        let half = kept(&c);
        c.scene_fraction = 0.25;
        let quarter = kept(&c);
        assert!((1800..2200).contains(&half.len()), "{}", half.len());
        assert!((850..1150).contains(&quarter.len()), "{}", quarter.len());
        assert!(quarter.iter().all(|q| half.contains(q)), "nested");
        let back: TrainConfig = serde_json::from_value(serde_json::to_value(&c).unwrap()).unwrap();
        assert_eq!(back.scene_fraction, 0.25);
        c.scene_fraction = 0.0;
        assert!(
            matches!(c.validate(), Err(TrainerError::Config { field, .. }) if field == "scene_fraction")
        );
    }
}
