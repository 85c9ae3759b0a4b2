//! Job specs: the TOML an operator submits, validated in full — every key known, every value in
//! range, the output writable — before any work starts. Errors name the key.
//!
//! ```toml
//! out = "out/demo"          # dataset root (created; must not hold a finished dataset), or
//!                           # s3://bucket/prefix, gs://bucket/prefix (credentials from AWS_* /
//!                           # GOOGLE_* environment variables, as the clouds' tools read them)
//! preset = "demo"           # smoke | demo | thesis: the generation spec to start from
//! seed = 7                  # job seed (overrides the preset's)
//! [generation]              # optional overrides of the preset, e.g.
//! jenga = { params = [5, 6], scenes_per_param = 100 }
//! [render]                  # renderer settings (backend = "osmesa" | "egl", views, ...)
//! [split]                   # fractions = [0.7, 0.15, 0.15], balance = "none" | "equal"
//! [shards]                  # scenarios_per_shard = 64, target_mib = 128
//! [tasks]                   # scenes_per_task = 4, lease_s = 60, max_failures = 3
//! [labels]                  # extraction = "kinematic", cross_check = N, friction_skew = D,
//!                           # load_share_margin = M (kinematic: 0.15 unless set; 0 = off)
//! ```
//!
//!
//! `labels_only = true` (top level) makes a physics-only job: labels in `<out>/labels.jsonl`.

use std::path::Path;

use serde::{Deserialize, Serialize};

use farm_dataset::{DatasetError, Location, Store};
use farm_plan::dataset::DatasetConfig;
use farm_plan::render::RenderConfig;
use farm_plan::split::SplitConfig;
use farm_plan::{GenSpec, Preset};

use crate::error::{CoordError, Result};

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

/// `[labels]`: the labelling choices a dataset is cited by (shorthands for
/// `generation.label.*`).
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct LabelsSection {
    /// `gripper`, `pull` or `kinematic` (docs/physics.md "Extraction models").
    #[serde(default)]
    extraction: Option<String>,
    /// Cross-check the first N scenes of each (type, param) in MuJoCo physics.
    #[serde(default)]
    cross_check: Option<u32>,
    /// The friction-skew check's relative skew (0 = off, docs/physics.md).
    #[serde(default)]
    friction_skew: Option<f64>,
    /// The load-share rule's margin (0 = off, `kinematic` only, 0.15 for it unless set;
    /// docs/physics.md).
    #[serde(default)]
    load_share_margin: Option<f64>,
}

/// The file as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSpec {
    #[serde(default)]
    labels: Option<LabelsSection>,
    out: String,
    #[serde(default)]
    preset: Option<String>,
    #[serde(default)]
    seed: Option<u64>,
    #[serde(default)]
    generation: Option<toml::Table>,
    #[serde(default)]
    render: RenderConfig,
    #[serde(default)]
    split: SplitConfig,
    #[serde(default)]
    shards: ShardSettings,
    #[serde(default)]
    tasks: TaskSettings,
    #[serde(default)]
    labels_only: bool,
}

/// A validated job spec.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobSpec {
    /// Dataset root: a directory, `s3://bucket/prefix` or `gs://bucket/prefix`.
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

fn spec_err(path: &str, field: &str, message: impl Into<String>) -> CoordError {
    CoordError::Spec {
        path: path.into(),
        field: field.into(),
        message: message.into(),
    }
}

impl JobSpec {
    /// Parses a spec the state store kept, as [`JobSpec::parse`] does, except that a spec
    /// stored before the extraction models were named (no `generation.label.extraction`) keeps
    /// the model its finished tasks were labelled with
    /// ([`farm_plan::config::ExtractionModel::LEGACY`]), and one stored before contact
    /// recycling was turned off (no `generation.physics.contact_recycling`) keeps it on, and one
    /// stored before the load-share rule was the default (no
    /// `generation.label.load_share_margin`) keeps it off: a resumed job never changes its
    /// physics or its labelling halfway through its dataset.
    pub fn parse_stored(path: &str, text: &str) -> Result<Self> {
        let mut spec = Self::parse(path, text)?;
        let table = text.parse::<toml::Table>().ok();
        let stored = |section: &str, key: &str| {
            table
                .as_ref()
                .and_then(|t| t.get("generation")?.get(section)?.get(key))
                .is_some()
        };
        if !stored("label", "extraction") {
            spec.generation.label.extraction = farm_plan::config::ExtractionModel::LEGACY;
        }
        if !stored("physics", "contact_recycling") {
            spec.generation.physics.contact_recycling =
                farm_plan::config::legacy_contact_recycling();
        }
        if !stored("label", "load_share_margin") {
            // Stored before the load-share rule was the default (generator version 4).
            spec.generation.label.load_share_margin = 0.0;
        }
        Ok(spec)
    }

    /// Parses and validates TOML text; `path` names it in errors. Does not touch the disk.
    pub fn parse(path: &str, text: &str) -> Result<Self> {
        if text.len() > MAX_SPEC_BYTES {
            return Err(spec_err(
                path,
                "<toml>",
                format!(
                    "expected at most {MAX_SPEC_BYTES} bytes, got {}",
                    text.len()
                ),
            ));
        }
        let de = toml::Deserializer::parse(text)
            .map_err(|e| spec_err(path, "<toml>", e.message().to_string()))?;
        let raw: RawSpec = serde_path_to_error::deserialize(de).map_err(|e| {
            let field = e.path().to_string();
            spec_err(path, &field, e.inner().message().to_string())
        })?;
        let preset = Preset::from_name(raw.preset.as_deref().unwrap_or("demo"))
            .map_err(|e| spec_err(path, "preset", e.to_string()))?;
        let mut generation = preset.spec();
        if let Some(over) = raw.generation {
            let mut base = serde_json::to_value(&generation)
                .map_err(|e| spec_err(path, "generation", e.to_string()))?;
            let over = serde_json::to_value(over)
                .map_err(|e| spec_err(path, "generation", e.to_string()))?;
            let names = |key: &str| over.pointer(&format!("/label/{key}")).is_some();
            // A model named without a margin gets that model's own (the preset's is the
            // default model's).
            let model_alone = names("extraction") && !names("load_share_margin");
            merge(&mut base, over);
            generation = serde_path_to_error::deserialize(base).map_err(|e| {
                spec_err(
                    path,
                    &format!("generation.{}", e.path()),
                    e.inner().to_string(),
                )
            })?;
            if model_alone {
                let model = generation.label.extraction;
                generation.label.set_extraction(model);
            }
        }
        if let Some(seed) = raw.seed {
            generation.seed = seed;
        }
        if let Some(labels) = &raw.labels {
            if let Some(name) = &labels.extraction {
                let model =
                    farm_plan::config::ExtractionModel::from_name(name).ok_or_else(|| {
                        spec_err(
                            path,
                            "labels.extraction",
                            format!("expected gripper, pull or kinematic, got {name:?}"),
                        )
                    })?;
                generation.label.set_extraction(model);
            }
            if let Some(n) = labels.cross_check {
                generation.label.cross_check_scenes_per_param = n;
            }
            if let Some(d) = labels.friction_skew {
                generation.label.friction_skew = d;
            }
            if let Some(m) = labels.load_share_margin {
                generation.label.load_share_margin = m;
            }
        }
        generation
            .validate()
            .map_err(|e| spec_err(path, "generation", e.to_string()))?;
        raw.render
            .validate()
            .map_err(|e| spec_err(path, "render", e.to_string()))?;
        raw.split
            .validate()
            .map_err(|e| spec_err(path, "split", e.to_string()))?;
        for (field, v, lo, hi) in [
            (
                "shards.scenarios_per_shard",
                u64::from(raw.shards.scenarios_per_shard),
                1,
                MAX_SCENARIOS_PER_SHARD,
            ),
            (
                "shards.target_mib",
                raw.shards.target_mib,
                1,
                MAX_TARGET_MIB,
            ),
            (
                "tasks.scenes_per_task",
                u64::from(raw.tasks.scenes_per_task),
                1,
                MAX_SCENES_PER_TASK,
            ),
            (
                "tasks.max_failures",
                u64::from(raw.tasks.max_failures),
                1,
                MAX_FAILURES,
            ),
        ] {
            if !(lo..=hi).contains(&v) {
                return Err(spec_err(
                    path,
                    field,
                    format!("expected {lo}..={hi}, got {v}"),
                ));
            }
        }
        if !(raw.tasks.lease_s.is_finite()
            && (MIN_LEASE_S..=MAX_LEASE_S).contains(&raw.tasks.lease_s))
        {
            return Err(spec_err(
                path,
                "tasks.lease_s",
                format!(
                    "expected {MIN_LEASE_S}..={MAX_LEASE_S} s, got {}",
                    raw.tasks.lease_s
                ),
            ));
        }
        for (name, kind) in [
            ("tower", &generation.tower),
            ("clutter", &generation.clutter),
            ("jenga", &generation.jenga),
        ] {
            if kind.params.len() > MAX_PARAMS {
                return Err(spec_err(
                    path,
                    &format!("generation.{name}.params"),
                    format!(
                        "expected at most {MAX_PARAMS} values, got {}",
                        kind.params.len()
                    ),
                ));
            }
        }
        if raw.out.is_empty() {
            return Err(spec_err(
                path,
                "out",
                "expected a directory, s3://bucket/prefix or gs://bucket/prefix",
            ));
        }
        let out = match Location::parse(&raw.out) {
            Ok(l) => l,
            Err(DatasetError::Location { message, .. }) => {
                return Err(spec_err(path, "out", format!("{:?}: {message}", raw.out)))
            }
            Err(e) => return Err(spec_err(path, "out", e.to_string())),
        };
        Ok(JobSpec {
            out,
            generation,
            render: raw.render,
            split: raw.split,
            shards: raw.shards,
            tasks: raw.tasks,
            labels_only: raw.labels_only,
        })
    }

    /// Reads and validates a spec file.
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(CoordError::io(path))?;
        Self::parse(&path.display().to_string(), &text)
    }

    /// The spec of a preset writing to `out`.
    pub fn preset(name: &str, out: &Location) -> Result<Self> {
        let text = format!(
            "out = {}\npreset = {}\n",
            toml_string(&out.to_string()),
            toml_string(name)
        );
        Self::parse("<preset>", &text)
    }

    /// The spec as TOML (what the state store records).
    pub fn to_toml(&self) -> Result<String> {
        let out = format!(
            "{}\nlabels_only = {}",
            toml_string(&self.out.to_string()),
            self.labels_only
        );
        let rest = Generated {
            generation: &self.generation,
            render: &self.render,
            split: &self.split,
            shards: &self.shards,
            tasks: &self.tasks,
        };
        let body =
            toml::to_string(&rest).map_err(|e| spec_err("<spec>", "<toml>", e.to_string()))?;
        Ok(format!("out = {out}\n{body}"))
    }

    /// Checks the output can be written (creates it) and holds no finished dataset. For object
    /// storage this is a real round trip (a probe object written and deleted), so bad
    /// credentials, a missing bucket or an unreachable endpoint fail the submission, not the
    /// first shard.
    pub fn check_output(&self) -> Result<()> {
        let out = &self.out;
        let bad = |m: String| spec_err("<spec>", "out", format!("{out}: {m}"));
        if let Some(dir) = out.as_local() {
            std::fs::create_dir_all(dir).map_err(|e| bad(format!("cannot create: {e}")))?;
        }
        let store = Store::open(out).map_err(|e| bad(e.to_string()))?;
        let reason = |e: DatasetError| match e {
            DatasetError::Io { cause, .. } => cause.to_string(),
            DatasetError::Remote { message, .. } => message,
            other => other.to_string(),
        };
        if store
            .size(farm_dataset::MANIFEST_NAME)
            .map_err(|e| bad(format!("cannot be read: {}", reason(e))))?
            .is_some()
        {
            return Err(bad("already holds a finished dataset".into()));
        }
        let probe = ".farm-write-probe";
        store
            .write(probe, Vec::new())
            .map_err(|e| bad(format!("not writable: {}", reason(e))))?;
        let _ = store.delete(probe);
        // Object stores have no folders; a local output gets its split folders for the workers.
        if let Some(dir) = out.as_local() {
            for split in farm_plan::split::Split::ALL {
                let d = dir.join(split.as_str());
                std::fs::create_dir_all(&d)
                    .map_err(|e| bad(format!("cannot create {}: {e}", d.display())))?;
            }
        }
        Ok(())
    }

    /// The dataset settings the shared planning functions take.
    pub fn dataset_config(&self) -> DatasetConfig {
        DatasetConfig {
            render: self.render.clone(),
            split: self.split.clone(),
            scenarios_per_shard: self.shards.scenarios_per_shard as usize,
            shard_target_bytes: self.shards.target_mib.saturating_mul(1 << 20),
            threads: 1,
        }
    }
}

#[derive(Serialize)]
struct Generated<'a> {
    generation: &'a GenSpec,
    render: &'a RenderConfig,
    split: &'a SplitConfig,
    shards: &'a ShardSettings,
    tasks: &'a TaskSettings,
}

fn toml_string(s: &str) -> String {
    toml::Value::String(s.to_string()).to_string()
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
mod tests {
    use super::*;

    /// A stored spec as an older version wrote it: every `key = …` line dropped (there must
    /// be one).
    fn without_key(stored: &str, key: &str) -> String {
        let old: String = stored
            .lines()
            .filter(|l| !l.starts_with(&format!("{key} =")))
            .map(|l| format!("{l}\n"))
            .collect();
        assert_ne!(old, stored, "no {key} line to drop");
        old
    }

    fn err(text: &str) -> String {
        JobSpec::parse("job.toml", text).unwrap_err().to_string()
    }

    #[test]
    fn every_example_job_file_parses_and_the_degraded_copy_differs_only_in_its_images() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples");
        let mut seen = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "toml") {
                JobSpec::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
                seen += 1;
            }
        }
        assert!(seen >= 3, "{seen} job files in {}", dir.display());
        // Same scenes and labels, so the same splits: only the render noise may differ.
        let clean = JobSpec::read(&dir.join("clutter-4000.toml")).unwrap();
        let mut degraded = JobSpec::read(&dir.join("clutter-4000-degraded.toml")).unwrap();
        assert!(degraded.render.camera_jitter_m > 0.0 && degraded.render.depth_noise_m > 0.0);
        assert_ne!(degraded.out, clean.out);
        degraded.render.camera_jitter_m = clean.render.camera_jitter_m;
        degraded.render.depth_noise_m = clean.render.depth_noise_m;
        degraded.out = clean.out.clone();
        assert_eq!(degraded, clean);
    }

    #[test]
    fn presets_and_overrides_parse() {
        let s = JobSpec::parse(
            "job.toml",
            "out = \"/tmp/x\"\npreset = \"smoke\"\nseed = 9\n[generation]\njenga = { params = [6], scenes_per_param = 2 }\n[split]\nbalance = \"equal\"\n",
        )
        .unwrap();
        assert_eq!(s.generation.seed, 9);
        assert_eq!(s.generation.jenga.params, vec![6]);
        assert_eq!(s.generation.tower, Preset::Smoke.spec().tower);
        let again = JobSpec::parse("again", &s.to_toml().unwrap()).unwrap();
        assert_eq!(again, s);
    }

    #[test]
    fn the_labels_section_names_the_extraction_model_and_the_cross_check() {
        let s = JobSpec::parse(
            "job.toml",
            "out = \"/tmp/x\"\npreset = \"smoke\"\n[labels]\nextraction = \"pull\"\ncross_check = 3\nfriction_skew = 0.05\n",
        )
        .unwrap();
        let l = &s.generation.label;
        assert_eq!(l.extraction, farm_plan::config::ExtractionModel::Pull);
        assert_eq!(l.cross_check_scenes_per_param, 3);
        assert_eq!(l.friction_skew, 0.05);
        let k = JobSpec::parse(
            "job.toml",
            "out = \"/tmp/x\"\npreset = \"smoke\"\n[labels]\nload_share_margin = 0.2\n",
        )
        .unwrap();
        assert_eq!(k.generation.label.load_share_margin, 0.2);
        assert_eq!(JobSpec::parse("again", &k.to_toml().unwrap()).unwrap(), k);
        // Stored and rebuilt through the full TOML, as the coordinator's state store does.
        let again = JobSpec::parse("again", &s.to_toml().unwrap()).unwrap();
        assert_eq!(again, s);
        // A spec stored before the models were named resumes with the gripper it was labelled
        // with; a new spec without a [labels] section gets the default.
        let stored = s.to_toml().unwrap();
        let old = without_key(&stored, "extraction");
        assert_eq!(
            JobSpec::parse_stored("old", &old)
                .unwrap()
                .generation
                .label
                .extraction,
            farm_plan::config::ExtractionModel::Gripper
        );
        assert_eq!(JobSpec::parse_stored("again", &stored).unwrap(), s);
        // A pull spec is stored with the rule off, and resumes so.
        assert!(stored.contains("load_share_margin = 0.0"), "{stored}");
        assert_eq!(s.generation.label.load_share_margin, 0.0);
        // A spec stored before the rule was the default has no margin: it resumes without it,
        // whatever its model; a new one naming the default model gets the rule.
        let fresh_k = JobSpec::parse("new.toml", "out = \"/tmp/x\"\npreset = \"smoke\"\n")
            .unwrap()
            .to_toml()
            .unwrap();
        let before_rule = without_key(&fresh_k, "load_share_margin");
        let resumed = JobSpec::parse_stored("old", &before_rule)
            .unwrap()
            .generation
            .label;
        assert_eq!(
            (resumed.load_share_margin, resumed.load_share_cut()),
            (0.0, None)
        );
        let again = JobSpec::parse_stored("again", &fresh_k)
            .unwrap()
            .generation
            .label;
        assert_eq!(
            again.load_share_margin,
            farm_plan::config::DEFAULT_LOAD_SHARE_MARGIN
        );
        // The model named in [generation.label] without a margin takes that model's.
        let g = JobSpec::parse(
            "g.toml",
            "out = \"/tmp/x\"\n[generation.label]\nextraction = \"gripper\"\n",
        )
        .unwrap();
        assert_eq!(g.generation.label.load_share_margin, 0.0);
        // Likewise a spec stored before contact recycling was turned off keeps it on.
        assert!(!s.generation.physics.contact_recycling);
        let before_recycling = without_key(&stored, "contact_recycling");
        assert!(
            JobSpec::parse_stored("old", &before_recycling)
                .unwrap()
                .generation
                .physics
                .contact_recycling
        );
        let fresh = JobSpec::parse("new.toml", "out = \"/tmp/x\"\npreset = \"smoke\"\n").unwrap();
        assert_eq!(
            fresh.generation.label.extraction,
            farm_plan::config::ExtractionModel::Kinematic
        );
        // The choice reaches every shard's metadata and the manifest.
        let json = farm_plan::dataset::spec_json(&s.generation).unwrap();
        let meta = farm_plan::dataset::shard_metadata(&json, farm_plan::split::Split::Train);
        assert_eq!(meta["extraction_model"], "pull");
        assert_eq!(
            farm_plan::dataset::extraction_model(&json),
            farm_plan::config::ExtractionModel::Pull
        );
    }

    #[test]
    fn bad_specs_name_the_field() {
        let cases = [
            ("out = \"x\"\nbogus = 1\n", "bogus"),
            (
                "out = \"x\"\n[generation]\npyramid = { params = [1], scenes_per_param = 1 }\n",
                "pyramid",
            ),
            (
                "out = \"x\"\n[generation.tower]\nscenes_per_param = -3\nparams = [1]\n",
                "generation.tower.scenes_per_param",
            ),
            (
                "out = \"x\"\n[split]\nfractions = [0.9, 0.2, 0.1]\n",
                "split",
            ),
            (
                "out = \"x\"\n[shards]\nscenarios_per_shard = 0\n",
                "shards.scenarios_per_shard",
            ),
            ("out = \"x\"\npreset = \"huge\"\n", "preset"),
            ("preset = \"demo\"\n", "out"),
            ("out = \"x\"\n[tasks]\nlease_s = -1.0\n", "tasks.lease_s"),
            ("out = \"x\"\n[tasks]\nlease_s = 1e30\n", "tasks.lease_s"),
            (
                "out = \"x\"\n[tasks]\nscenes_per_task = 4000000000\n",
                "tasks.scenes_per_task",
            ),
            ("out = \"x\"\n[tasks]\nmax_failures = 1000\n", "tasks.max_failures"),
            ("out = \"x\"\n[shards]\ntarget_mib = 99999999\n", "shards.target_mib"),
            (
                "out = \"x\"\n[generation]\ntower = { params = [1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1], scenes_per_param = 1 }\n",
                "generation.tower.params",
            ),
            ("out = [", "<toml>"),
            (
                "out = \"x\"\n[labels]\nextraction = \"vrep\"\n",
                "labels.extraction",
            ),
            ("out = \"x\"\n[labels]\nreferee = 1\n", "labels.referee"),
            (
                "out = \"x\"\n[labels]\ncross_check = 999999999\n",
                "cross_check_scenes_per_param",
            ),
            (
                "out = \"x\"\n[labels]\nfriction_skew = 0.7\n",
                "label.friction_skew",
            ),
            (
                "out = \"x\"\n[labels]\nload_share_margin = 0.5\n",
                "label.load_share_margin",
            ),
            (
                "out = \"x\"\n[labels]\nextraction = \"gripper\"\nload_share_margin = 0.2\n",
                "label.load_share_margin",
            ),
            (
                "out = \"x\"\n[labels]\nfriction_skew = 0.05\nload_share_margin = 0.2\n",
                "label.load_share_margin",
            ),
        ];
        for (text, field) in cases {
            let e = err(text);
            assert!(
                e.starts_with("job.toml: ") && e.contains(field),
                "{text:?}: {e}"
            );
        }
    }

    #[test]
    fn an_unwritable_output_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("a-file");
        std::fs::write(&file, b"").unwrap();
        let s = JobSpec::preset("smoke", &Location::Local(file.join("sub"))).unwrap();
        let e = s.check_output().unwrap_err().to_string();
        assert!(e.contains("out") && e.contains("cannot create"), "{e}");
        let s = JobSpec::preset("smoke", &Location::Local(dir.path().join("ok"))).unwrap();
        s.check_output().unwrap();
    }
}
