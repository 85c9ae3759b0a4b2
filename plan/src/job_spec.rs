//! The job spec, the one grammar of a job: [`JobSpec`] is what a TOML file or a command's flags
//! set (every field optional, nothing defaulted), and [`JobSpec::resolve`] is the one step that
//! turns it into a [`ResolvedSpec`] — preset, overlays, every default, every bound checked once.
//!
//! ```toml
//! out = "out/demo"          # dataset root (created; must not hold a finished dataset), or
//!                           # s3://bucket/prefix, gs://bucket/prefix
//! preset = "demo"           # smoke | demo | thesis: the generation spec to start from
//! seed = 7                  # job seed (overrides the preset's)
//! [generation]              # overrides of the preset, key by key, e.g.
//! jenga = { params = [5, 6], scenes_per_param = 100 }
//! [render]                  # renderer settings (backend = "osmesa" | "egl", views, ...)
//! [split]                   # fractions = [0.7, 0.15, 0.15], balance = "none" | "equal"
//! [shards]                  # scenarios_per_shard = 64, target_mib = 128
//! [tasks]                   # scenes_per_task = 4, lease_s = 60, max_failures = 3
//! [labels]                  # extraction = "kinematic", cross_check = N, friction_skew = D,
//!                           # load_share_margin = M (docs/labels.md)
//! ```
//!
//! `labels_only = true` (top level) makes a physics-only job: labels in `<out>/labels.jsonl`.
//! `farm label`, `render`, `generate` and `local` build the same [`JobSpec`] from their flags
//! (on top of `--job FILE.toml` where they take one), so a flag and a key are one setting.

use std::path::Path;

use serde::{Deserialize, Serialize};

use farm_dataset::{DatasetError, Location};

use crate::config::default_load_share_margin;
use crate::error::{PlanError, Result};
use crate::render_config::RenderConfig;
use crate::shard_plan::DatasetConfig;
use crate::spec::{GenSpec, Preset};
use crate::split::SplitConfig;
use crate::versions::{GeneratorVersion, StoredGeneration};
use farm_schemas::ExtractionModel;

/// Most scenarios in one shard.
pub const MAX_SCENARIOS_PER_SHARD: u64 = 100_000;
/// Largest shard size target (MiB).
pub const MAX_TARGET_MIB: u64 = 4096;
/// Most scenes in one label task.
pub const MAX_SCENES_PER_TASK: u64 = 10_000;
/// Largest quarantine threshold.
pub const MAX_FAILURES: u64 = 100;
/// Shortest lease (s).
pub const MIN_LEASE_S: f64 = 0.1;
/// Longest lease (s): one day. A longer one would hide a dead worker for longer than any
/// task takes.
pub const MAX_LEASE_S: f64 = 86_400.0;
/// Most parameter values (block or layer counts) per scene kind.
pub const MAX_PARAMS: usize = 64;
/// Largest job spec text accepted (bytes).
pub const MAX_SPEC_BYTES: usize = 256 * 1024;
/// The preset a spec that names none starts from.
pub const DEFAULT_PRESET: &str = "demo";

/// Shard settings.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ShardSettings {
    /// Most scenarios per shard.
    pub scenarios_per_shard: u32,
    /// Target shard size (MiB).
    pub target_mib: u64,
}

impl Default for ShardSettings {
    fn default() -> Self {
        ShardSettings {
            scenarios_per_shard: 64,
            target_mib: 128,
        }
    }
}

/// Task and lease settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TaskSettings {
    /// Scenes per phase-1 (label) task.
    pub scenes_per_task: u32,
    /// Lease length without a heartbeat (s).
    pub lease_s: f64,
    /// Failures (errors or expired leases) after which a task is quarantined.
    pub max_failures: u32,
}

impl Default for TaskSettings {
    fn default() -> Self {
        TaskSettings {
            scenes_per_task: 4,
            lease_s: 60.0,
            max_failures: 3,
        }
    }
}

/// `[labels]`: the labelling choices a dataset is cited by (docs/labels.md); each one is a
/// shorthand for its `generation.label.*` key and wins over it.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LabelsSection {
    /// `gripper`, `pull` or `kinematic`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub extraction: Option<String>,
    /// Cross-check the first N scenes of each (type, param) in MuJoCo physics.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cross_check: Option<u32>,
    /// The friction-skew check's relative skew (0 = off).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub friction_skew: Option<f64>,
    /// The load-share rule's margin (0 = off); unset, the extraction model's default.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub load_share_margin: Option<f64>,
    /// `[labels.ensemble]`: the rollouts behind `p_safe` (`generation.label.ensemble`'s keys).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ensemble: Option<toml::Table>,
}

impl LabelsSection {
    /// Sets `[labels.ensemble]`'s `key` (a command's flag), the table's other keys kept.
    pub fn set_ensemble(&mut self, key: &str, value: impl Into<toml::Value>) {
        self.ensemble
            .get_or_insert_with(toml::Table::new)
            .insert(key.to_string(), value.into());
    }
}

/// A job as written, in a TOML file or by a command's flags: nothing here is defaulted or
/// checked across fields yet; [`JobSpec::resolve`] does both, once.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct JobSpec {
    /// Dataset root: a directory, `s3://bucket/prefix` or `gs://bucket/prefix`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub out: Option<String>,
    /// The preset the generation spec starts from ([`DEFAULT_PRESET`] when unset).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub preset: Option<String>,
    /// Job seed (the preset's when unset).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// `[labels]` shorthands.
    pub labels: LabelsSection,
    /// Overrides of the preset's generation spec, key by key (`GenSpec`'s keys).
    pub generation: toml::Table,
    /// Renderer settings.
    pub render: RenderConfig,
    /// Split settings.
    pub split: SplitConfig,
    /// Shard settings.
    pub shards: ShardSettings,
    /// Task settings.
    pub tasks: TaskSettings,
    /// A physics-only job: no rendering, labels to `<out>/labels.jsonl`.
    pub labels_only: bool,
}

/// A job with every choice made: what the coordinator stores, plans and leases, and what
/// shards and the manifest record. No field is optional and none depends on another's order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResolvedSpec {
    /// Dataset root.
    pub out: Location,
    /// What to generate and label.
    pub generation: GenSpec,
    /// Renderer settings.
    pub render: RenderConfig,
    /// Split settings.
    pub split: SplitConfig,
    /// Shard settings.
    pub shards: ShardSettings,
    /// Task settings.
    pub tasks: TaskSettings,
    /// A physics-only job: phase 1 and the split plan, labels to `<out>/labels.jsonl`, no
    /// rendering (the manifest lists no shards).
    pub labels_only: bool,
}

/// TOML text of at most `max` bytes into `T`, every error naming `path` and the key.
pub(crate) fn parse_toml<T: serde::de::DeserializeOwned>(
    path: &str,
    text: &str,
    max: usize,
) -> Result<T> {
    if text.len() > max {
        return Err(PlanError::spec(
            path,
            "<toml>",
            format!("expected at most {max} bytes, got {}", text.len()),
        ));
    }
    let de = toml::Deserializer::parse(text)
        .map_err(|e| PlanError::spec(path, "<toml>", e.message()))?;
    serde_path_to_error::deserialize(de).map_err(|e| {
        let field = e.path().to_string();
        PlanError::spec(path, &field, e.inner().message())
    })
}

fn json_value<T: Serialize>(path: &str, field: &str, v: &T) -> Result<serde_json::Value> {
    serde_json::to_value(v).map_err(|e| PlanError::spec(path, field, e.to_string()))
}

impl JobSpec {
    /// Parses TOML text (bounded in size, every key known); `path` names it in errors.
    pub fn parse(path: &str, text: &str) -> Result<Self> {
        parse_toml(path, text, MAX_SPEC_BYTES)
    }

    /// Reads a spec file.
    pub fn read(path: &Path) -> Result<Self> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|e| PlanError::spec(&shown, "<file>", e.to_string()))?;
        Self::parse(&shown, &text)
    }

    /// A spec that names only a preset.
    pub fn for_preset(name: &str) -> Self {
        JobSpec {
            preset: Some(name.to_string()),
            ..JobSpec::default()
        }
    }

    /// Sets one `[generation]` key (a flag's overlay), e.g. `["tower", "scenes_per_param"]`.
    pub fn set_generation(&mut self, key: &[&str], value: impl Into<toml::Value>) {
        let Some((last, tables)) = key.split_last() else {
            return;
        };
        let mut table = &mut self.generation;
        for name in tables {
            let slot = table
                .entry(name.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            if !slot.is_table() {
                *slot = toml::Value::Table(toml::Table::new());
            }
            let toml::Value::Table(t) = slot else {
                return;
            };
            table = t;
        }
        table.insert(last.to_string(), value.into());
    }

    /// The generation spec alone: the preset, `[generation]` overlaid key by key, the
    /// `[labels]` shorthands, the seed, then the defaults that depend on other fields (the
    /// load-share margin follows the extraction model unless named), then validation.
    pub fn resolve_generation(&self, path: &str) -> Result<GenSpec> {
        let preset = Preset::from_name(self.preset.as_deref().unwrap_or(DEFAULT_PRESET))
            .map_err(|e| PlanError::spec(path, "preset", e.to_string()))?;
        let mut base = json_value(path, "generation", &preset.spec())?;
        let mut over = json_value(path, "generation", &self.generation)?;
        // A spec written in the flat label grammar of generator versions ≤ 8 reads as it did.
        if let Some(serde_json::Value::Object(label)) = over.get_mut("label") {
            crate::versions::group_label_keys(label).map_err(|e| match e {
                PlanError::Config { field, message } => {
                    PlanError::spec(path, &format!("generation.{field}"), message)
                }
                other => other,
            })?;
        }
        let names_margin = over.pointer("/label/load_share/margin").is_some();
        // An ensemble table that names no size asks for the default one, whatever the preset's.
        let sized = |mut t: serde_json::Value| {
            if let Some(t) = t.as_object_mut() {
                t.entry("rollouts")
                    .or_insert(serde_json::Value::from(crate::config::DEFAULT_ROLLOUTS));
            }
            t
        };
        if let Some(e) = over.pointer_mut("/label/ensemble") {
            *e = sized(e.take());
        }
        merge(&mut base, over);
        if let Some(ensemble) = &self.labels.ensemble {
            let over = serde_json::json!({ "label": { "ensemble": sized(json_value(path, "labels.ensemble", ensemble)?) } });
            merge(&mut base, over);
        }
        let mut generation: GenSpec = serde_path_to_error::deserialize(base).map_err(|e| {
            let at = e.path().to_string();
            let field = match at.strip_prefix("label.ensemble") {
                Some(rest) if self.labels.ensemble.is_some() => format!("labels.ensemble{rest}"),
                _ => format!("generation.{at}"),
            };
            PlanError::spec(path, &field, e.inner().to_string())
        })?;
        let label = &mut generation.label;
        if let Some(name) = &self.labels.extraction {
            label.extraction.model = ExtractionModel::from_name(name).ok_or_else(|| {
                PlanError::spec(
                    path,
                    "labels.extraction",
                    format!("expected gripper, pull or kinematic, got {name:?}"),
                )
            })?;
        }
        label.load_share.margin = match self.labels.load_share_margin {
            Some(m) => m,
            None if names_margin => label.load_share.margin,
            None => default_load_share_margin(label.extraction.model),
        };
        if let Some(n) = self.labels.cross_check {
            label.referee.scenes_per_param = n;
        }
        if let Some(d) = self.labels.friction_skew {
            label.extraction.friction_skew = d;
        }
        if let Some(seed) = self.seed {
            generation.seed = seed;
        }
        generation.resolve_steps();
        check_generation(path, &generation)?;
        Ok(generation)
    }

    /// Resolves the whole job: [`JobSpec::resolve_generation`], then the render, split, shard
    /// and task settings checked, and the output parsed. Does not touch the disk.
    pub fn resolve(&self, path: &str) -> Result<ResolvedSpec> {
        let generation = self.resolve_generation(path)?;
        self.resolve_around(path, generation)
    }

    /// The job around a generation spec resolved already (by [`JobSpec::resolve_generation`],
    /// or read back from the stored form): the render, split, shard and task settings checked,
    /// the output parsed.
    fn resolve_around(&self, path: &str, generation: GenSpec) -> Result<ResolvedSpec> {
        let render = self.resolve_render(path)?;
        self.split
            .validate()
            .map_err(|e| PlanError::spec(path, "split", e.to_string()))?;
        let (shards, tasks) = (&self.shards, &self.tasks);
        for (field, v, lo, hi) in [
            (
                "shards.scenarios_per_shard",
                u64::from(shards.scenarios_per_shard),
                1,
                MAX_SCENARIOS_PER_SHARD,
            ),
            ("shards.target_mib", shards.target_mib, 1, MAX_TARGET_MIB),
            (
                "tasks.scenes_per_task",
                u64::from(tasks.scenes_per_task),
                1,
                MAX_SCENES_PER_TASK,
            ),
            (
                "tasks.max_failures",
                u64::from(tasks.max_failures),
                1,
                MAX_FAILURES,
            ),
        ] {
            if !(lo..=hi).contains(&v) {
                return Err(PlanError::spec(
                    path,
                    field,
                    format!("expected {lo}..={hi}, got {v}"),
                ));
            }
        }
        if !(tasks.lease_s.is_finite() && (MIN_LEASE_S..=MAX_LEASE_S).contains(&tasks.lease_s)) {
            return Err(PlanError::spec(
                path,
                "tasks.lease_s",
                format!(
                    "expected {MIN_LEASE_S}..={MAX_LEASE_S} s, got {}",
                    tasks.lease_s
                ),
            ));
        }
        let raw = self.out.as_deref().unwrap_or("");
        if raw.is_empty() {
            return Err(PlanError::spec(
                path,
                "out",
                "expected a directory, s3://bucket/prefix or gs://bucket/prefix",
            ));
        }
        let out = match Location::parse(raw) {
            Ok(l) => l,
            Err(DatasetError::Location { message, .. }) => {
                return Err(PlanError::spec(path, "out", format!("{raw:?}: {message}")))
            }
            Err(e) => return Err(PlanError::spec(path, "out", e.to_string())),
        };
        Ok(ResolvedSpec {
            out,
            generation,
            render,
            split: self.split.clone(),
            shards: self.shards.clone(),
            tasks: self.tasks.clone(),
            labels_only: self.labels_only,
        })
    }

    /// The renderer settings, checked (`farm render` takes these alone).
    pub fn resolve_render(&self, path: &str) -> Result<RenderConfig> {
        self.render
            .validate()
            .map_err(|e| PlanError::spec(path, "render", e.to_string()))?;
        Ok(self.render.clone())
    }

    /// Parses and resolves TOML text in one go (what `farm submit` and the coordinator do
    /// with a submitted spec).
    pub fn parse_resolved(path: &str, text: &str) -> Result<ResolvedSpec> {
        Self::parse(path, text)?.resolve(path)
    }
}

/// The stored form's version key: a stored spec names the generator version that wrote it.
const STORED_VERSION_KEY: &str = "generator_version";

impl ResolvedSpec {
    /// The spec of a preset writing to `out`.
    pub fn preset(name: &str, out: &Location) -> Result<Self> {
        JobSpec {
            out: Some(out.to_string()),
            ..JobSpec::for_preset(name)
        }
        .resolve("<preset>")
    }

    /// The spec as written back: a [`JobSpec`] that resolves to this one.
    pub fn to_job_spec(&self) -> Result<JobSpec> {
        let generation = toml::Table::try_from(&self.generation)
            .map_err(|e| PlanError::config("generation", e.to_string()))?;
        Ok(JobSpec {
            out: Some(self.out.to_string()),
            preset: None,
            seed: None,
            labels: LabelsSection::default(),
            generation,
            render: self.render.clone(),
            split: self.split.clone(),
            shards: self.shards.clone(),
            tasks: self.tasks.clone(),
            labels_only: self.labels_only,
        })
    }

    /// The stored form (what the coordinator's state store keeps): TOML of the whole resolved
    /// spec, with the generator version that wrote it.
    pub fn to_stored(&self) -> Result<String> {
        let body = toml::to_string(&self.to_job_spec()?)
            .map_err(|e| PlanError::config("<toml>", e.to_string()))?;
        Ok(format!(
            "{STORED_VERSION_KEY} = {}\n{body}",
            toml::Value::String(GeneratorVersion::CURRENT.as_str().into())
        ))
    }

    /// Reads a stored spec of any generator version: its generation table is upgraded to the
    /// current version ([`StoredGeneration::upgrade`]) with the values that version labelled
    /// with, so a resumed job never changes its physics or labels halfway through its dataset,
    /// and read as written, with no preset underneath (a key it lacks is an error, not
    /// today's preset value).
    pub fn from_stored(path: &str, text: &str) -> Result<Self> {
        let mut table: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| PlanError::spec(path, "<toml>", e.message()))?;
        let version = match table.remove(STORED_VERSION_KEY) {
            Some(toml::Value::String(v)) => Some(
                GeneratorVersion::parse(&v)
                    .map_err(|e| PlanError::spec(path, STORED_VERSION_KEY, e.to_string()))?,
            ),
            Some(other) => {
                return Err(PlanError::spec(
                    path,
                    STORED_VERSION_KEY,
                    format!("expected a string, got {other}"),
                ))
            }
            None => None,
        };
        let generation = json_value(
            path,
            "generation",
            &table
                .remove("generation")
                .unwrap_or_else(|| toml::Table::new().into()),
        )?;
        let stored = match version {
            Some(version) => StoredGeneration {
                version,
                json: generation,
            },
            None => StoredGeneration::unversioned(generation),
        };
        // Read as it was written, with no preset underneath: a stored spec of the current
        // version holds every key, and an older one gets its missing keys from `upgrade`.
        let generation = stored.upgrade().map_err(|e| match e {
            PlanError::Config { field, message } => PlanError::spec(path, &field, message),
            other => other,
        })?;
        check_generation(path, &generation)?;
        let spec: JobSpec = serde_path_to_error::deserialize(toml::Value::Table(table))
            .map_err(|e| PlanError::spec(path, &e.path().to_string(), e.inner().message()))?;
        spec.resolve_around(path, generation)
    }

    /// The dataset settings the shared planning functions take.
    pub fn dataset_config(&self, threads: usize) -> DatasetConfig {
        DatasetConfig {
            render: self.render.clone(),
            split: self.split.clone(),
            scenarios_per_shard: self.shards.scenarios_per_shard as usize,
            shard_target_bytes: self.shards.target_mib.saturating_mul(1 << 20),
            threads,
        }
    }
}

/// The checks every resolved generation spec passes, from a file or read back: its settings'
/// own validation and the bound on its parameter lists.
fn check_generation(path: &str, generation: &GenSpec) -> Result<()> {
    generation
        .validate()
        .map_err(|e| PlanError::spec(path, "generation", e.to_string()))?;
    for (name, kind) in [
        ("tower", &generation.tower),
        ("clutter", &generation.clutter),
        ("jenga", &generation.jenga),
    ] {
        if kind.params.len() > MAX_PARAMS {
            return Err(PlanError::spec(
                path,
                &format!("generation.{name}.params"),
                format!(
                    "expected at most {MAX_PARAMS} values, got {}",
                    kind.params.len()
                ),
            ));
        }
    }
    Ok(())
}

/// Overlays `over` onto `base`, table by table.
fn merge(base: &mut serde_json::Value, over: serde_json::Value) {
    match (base, over) {
        (serde_json::Value::Object(b), serde_json::Value::Object(o)) => {
            for (k, v) in o {
                match b.get_mut(&k) {
                    Some(slot) if slot.is_object() && v.is_object() => merge(slot, v),
                    _ => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (b, o) => *b = o,
    }
}

#[cfg(test)]
mod tests;
