//! `manifest.json`: what a finished dataset holds. Written last and atomically; a directory
//! without one is an unfinished dataset.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Result, WorkerError};
use crate::summary::Summary;

/// File name of the manifest in a dataset directory.
pub const MANIFEST_NAME: &str = "manifest.json";
/// Version of the manifest layout.
pub const FORMAT_VERSION: u32 = 1;

/// One shard.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShardEntry {
    /// Path relative to the dataset directory.
    pub path: String,
    /// File size.
    pub bytes: u64,
    /// Hex SHA-256 of the file.
    pub sha256: String,
    /// Scenarios in it.
    pub scenarios: u64,
    /// Stable scenarios in it.
    pub positives: u64,
}

/// One split.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SplitEntry {
    /// Scenes assigned to the split.
    pub scenes: u64,
    /// Scenarios kept.
    pub scenarios: u64,
    /// Of which stable.
    pub positives: u64,
    /// Scenarios dropped by `balance = "equal"`.
    pub dropped_by_balance: u64,
    /// The shards, in order.
    pub shards: Vec<ShardEntry>,
}

/// The manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Manifest layout version.
    pub format_version: u32,
    /// `farm` version that generated the data.
    pub generator_version: String,
    /// Scenario schema version.
    pub schema_version: u32,
    /// The job spec, as JSON.
    pub job_spec: serde_json::Value,
    /// Splits by name (`train`, `val`, `test`).
    pub splits: BTreeMap<String, SplitEntry>,
    /// Scenes attempted, rejected (by reason) and scenarios labelled, per scene type.
    pub labelling: Summary,
    /// Largest gap between a split's stable fraction and the whole's (percentage points).
    pub max_stable_gap_pp: f64,
    /// Scenarios over all splits.
    pub total_scenarios: u64,
    /// Stable scenarios over all splits.
    pub total_positives: u64,
}

impl Manifest {
    /// Assembles the manifest (wall-clock time zeroed: the manifest is deterministic too).
    pub fn new(
        spec_json: String,
        splits: BTreeMap<String, SplitEntry>,
        summary: &Summary,
        gap_pp: f64,
    ) -> Self {
        let mut labelling = summary.clone();
        labelling.elapsed_s = 0.0;
        Manifest {
            format_version: FORMAT_VERSION,
            generator_version: crate::GENERATOR_VERSION.into(),
            schema_version: farm_schemas::SCHEMA_VERSION,
            job_spec: serde_json::from_str(&spec_json)
                .unwrap_or(serde_json::Value::String(spec_json)),
            total_scenarios: splits.values().map(|s| s.scenarios).sum(),
            total_positives: splits.values().map(|s| s.positives).sum(),
            splits,
            labelling,
            max_stable_gap_pp: gap_pp,
        }
    }

    /// Writes `dir/manifest.json` through a temporary file and a rename.
    pub fn write_atomically(&self, dir: &Path) -> Result<()> {
        let dest = dir.join(MANIFEST_NAME);
        let tmp = dir.join(format!(".{MANIFEST_NAME}.tmp"));
        let io = |source| WorkerError::Io {
            path: dest.display().to_string(),
            source,
        };
        let text = serde_json::to_vec_pretty(self)
            .map_err(|e| WorkerError::config("manifest", e.to_string()))?;
        {
            use std::io::Write;
            let mut f = std::fs::File::create(&tmp).map_err(io)?;
            f.write_all(&text).map_err(io)?;
            f.sync_all().map_err(io)?;
        }
        std::fs::rename(&tmp, &dest).map_err(io)
    }

    /// Reads a dataset's manifest; a directory without one is an unfinished dataset.
    pub fn read(dir: &Path) -> Result<Self> {
        let path = dir.join(MANIFEST_NAME);
        let text = std::fs::read_to_string(&path).map_err(|source| {
            if source.kind() == std::io::ErrorKind::NotFound {
                WorkerError::config(
                    "dataset",
                    format!("{}: no {MANIFEST_NAME}: an unfinished dataset (generation did not complete)", dir.display()),
                )
            } else {
                WorkerError::Io { path: path.display().to_string(), source }
            }
        })?;
        serde_json::from_str(&text)
            .map_err(|e| WorkerError::config("manifest", format!("{}: {e}", path.display())))
    }
}
