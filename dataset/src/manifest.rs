//! `manifest.json`: what a finished dataset holds. Written last and atomically; a directory
//! without one is an unfinished dataset.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{DatasetError, Result};
use crate::store::Store;

/// File name of the manifest in a dataset directory.
pub const MANIFEST_NAME: &str = "manifest.json";
/// Version of the manifest layout.
pub const FORMAT_VERSION: u32 = 1;

/// One shard.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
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
#[serde(deny_unknown_fields)]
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
    /// The extraction model behind the directional labels (`gripper`, `pull`, `kinematic`);
    /// manifests written before the models were named used `gripper`.
    #[serde(default = "default_extraction_model")]
    pub extraction_model: String,
    /// The job spec, as JSON.
    pub job_spec: serde_json::Value,
    /// Splits by name (`train`, `val`, `test`).
    pub splits: BTreeMap<String, SplitEntry>,
    /// Scenes attempted, rejected (by reason) and scenarios labelled, per scene type.
    pub labelling: serde_json::Value,
    /// Largest gap between a split's stable fraction and the whole's (percentage points).
    pub max_stable_gap_pp: f64,
    /// Scenarios over all splits.
    pub total_scenarios: u64,
    /// Stable scenarios over all splits.
    pub total_positives: u64,
    /// Tasks the job gave up on (quarantined), with why; empty for a complete dataset.
    #[serde(default)]
    pub quarantined: Vec<String>,
}

fn default_extraction_model() -> String {
    farm_schemas::ExtractionModel::LEGACY.as_str().into()
}

impl Manifest {
    /// Writes `dir/manifest.json` through a temporary file, an fsync and a rename.
    pub fn write_atomically(&self, dir: &Path) -> Result<()> {
        self.publish(&Store::local(dir))
    }

    /// Writes `manifest.json` at a dataset root, atomically (a local rename or one PUT): the
    /// manifest is what declares a dataset finished, so it is never seen half-written.
    pub fn publish(&self, store: &Store) -> Result<()> {
        let text = self.to_bytes(&store.shown(MANIFEST_NAME))?;
        store.write(MANIFEST_NAME, text)
    }

    /// The bytes [`Manifest::publish`] writes (`shown` names the file in an error).
    pub fn to_bytes(&self, shown: &str) -> Result<Vec<u8>> {
        serde_json::to_vec_pretty(self).map_err(|e| DatasetError::Manifest {
            path: shown.to_string(),
            message: e.to_string(),
        })
    }

    /// Reads a dataset's manifest; a directory without one is an unfinished dataset.
    pub fn read(dir: &Path) -> Result<Self> {
        Self::read_from(&Store::local(dir))
    }

    /// Reads the manifest at a dataset root (a directory or an object-store prefix).
    pub fn read_from(store: &Store) -> Result<Self> {
        let path = store.shown(MANIFEST_NAME);
        let bytes = store.read(MANIFEST_NAME).map_err(|e| match e {
            DatasetError::Io { cause, .. } if cause.kind() == std::io::ErrorKind::NotFound => {
                DatasetError::Unfinished {
                    dir: store.location().to_string(),
                }
            }
            other => other,
        })?;
        let m: Manifest = serde_json::from_slice(&bytes).map_err(|e| DatasetError::Manifest {
            path: path.clone(),
            message: e.to_string(),
        })?;
        m.validate(&path)?;
        Ok(m)
    }

    /// Totals agree with the splits, and no shard path leaves the dataset directory.
    fn validate(&self, path: &str) -> Result<()> {
        let bad = |message: String| DatasetError::Manifest {
            path: path.to_string(),
            message,
        };
        if self.format_version != FORMAT_VERSION {
            return Err(bad(format!(
                "format_version {} is not the supported {FORMAT_VERSION}",
                self.format_version
            )));
        }
        for (name, s) in &self.splits {
            let n: u64 = s.shards.iter().map(|x| x.scenarios).sum();
            let p: u64 = s.shards.iter().map(|x| x.positives).sum();
            if n != s.scenarios || p != s.positives {
                return Err(bad(format!(
                    "splits.{name}: shards hold {n} scenarios / {p} stable, the split says {} / {}",
                    s.scenarios, s.positives
                )));
            }
            for (i, sh) in s.shards.iter().enumerate() {
                let rel = Path::new(&sh.path);
                let escapes = rel.is_absolute()
                    || rel
                        .components()
                        .any(|c| !matches!(c, std::path::Component::Normal(_)));
                if escapes {
                    return Err(bad(format!(
                        "splits.{name}.shards[{i}].path {:?}: expected a relative path inside the dataset",
                        sh.path
                    )));
                }
                if sh.positives > sh.scenarios {
                    return Err(bad(format!(
                        "splits.{name}.shards[{i}]: {} stable of {} scenarios",
                        sh.positives, sh.scenarios
                    )));
                }
            }
        }
        let n: u64 = self.splits.values().map(|s| s.scenarios).sum();
        if n != self.total_scenarios {
            return Err(bad(format!(
                "total_scenarios {} but the splits hold {n}",
                self.total_scenarios
            )));
        }
        Ok(())
    }

    /// A split by name, or an error listing the ones there are.
    pub fn split(&self, name: &str) -> Result<&SplitEntry> {
        self.splits.get(name).ok_or_else(|| DatasetError::Manifest {
            path: "split".into(),
            message: format!(
                "no split {name:?}; the dataset has {:?}",
                self.splits.keys().collect::<Vec<_>>()
            ),
        })
    }

    /// Where a shard of this dataset lies.
    pub fn shard_path(dir: &Path, entry: &ShardEntry) -> PathBuf {
        dir.join(&entry.path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn manifest(path: &str, scenarios: u64) -> Manifest {
        let shard = ShardEntry {
            path: path.into(),
            bytes: 10,
            sha256: "00".into(),
            scenarios,
            positives: 1,
        };
        Manifest {
            format_version: FORMAT_VERSION,
            generator_version: "0".into(),
            extraction_model: "gripper".into(),
            schema_version: 1,
            job_spec: serde_json::Value::Null,
            splits: BTreeMap::from([(
                "train".to_string(),
                SplitEntry {
                    scenes: 1,
                    scenarios: 2,
                    positives: 1,
                    dropped_by_balance: 0,
                    shards: vec![shard],
                },
            )]),
            labelling: serde_json::Value::Null,
            max_stable_gap_pp: 0.0,
            total_scenarios: 2,
            total_positives: 1,
            quarantined: Vec::new(),
        }
    }

    #[test]
    fn manifests_round_trip_and_bad_ones_name_the_field() {
        let dir = tempfile::tempdir().unwrap();
        let e = Manifest::read(dir.path()).unwrap_err().to_string();
        assert!(e.contains("unfinished"), "{e}");
        let good = manifest("train/shard-00000.mcap", 2);
        good.write_atomically(dir.path()).unwrap();
        assert_eq!(Manifest::read(dir.path()).unwrap(), good);
        for (m, field) in [
            (manifest("../escape.mcap", 2), "splits.train.shards[0].path"),
            (manifest("/abs.mcap", 2), "splits.train.shards[0].path"),
            (manifest("train/a.mcap", 3), "splits.train"),
        ] {
            m.write_atomically(dir.path()).unwrap();
            let e = Manifest::read(dir.path()).unwrap_err().to_string();
            assert!(e.contains(field), "{e}");
        }
        std::fs::write(dir.path().join(MANIFEST_NAME), b"{\"format_version\": 1}").unwrap();
        let e = Manifest::read(dir.path()).unwrap_err().to_string();
        assert!(
            e.contains("manifest.json") && e.contains("missing field"),
            "{e}"
        );
    }
}
