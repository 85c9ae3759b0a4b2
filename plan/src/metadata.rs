//! What shards and the manifest say about the job that made them. Each is built from the
//! resolved generation spec by one function and read back by its inverse, through
//! [`StoredGeneration`] so data of every earlier generator version reads as the current one.

use std::collections::BTreeMap;

use farm_dataset::{Manifest, SplitEntry, FORMAT_VERSION};

use crate::error::{PlanError, Result};
use crate::spec::GenSpec;
use crate::split::Split;
use crate::summary::Summary;
use crate::versions::{GeneratorVersion, StoredGeneration};

/// The metadata record every shard of a job carries (MCAP metadata `farm`, a string map).
#[derive(Debug, Clone, PartialEq)]
pub struct ShardMetadata {
    /// The job's generation spec, at the current version once read.
    pub generation: GenSpec,
    /// The generator version that wrote the shard.
    pub generator_version: GeneratorVersion,
    /// The protobuf schema version of its messages.
    pub schema_version: u32,
    /// The split it belongs to.
    pub split: Split,
}

const KEYS: [&str; 6] = [
    "extraction_model",
    "generator_version",
    "job_spec",
    "load_share_margin",
    "schema_version",
    "split",
];

fn bad(key: &str, message: impl Into<String>) -> PlanError {
    PlanError::config(&format!("metadata.{key}"), message)
}

impl ShardMetadata {
    /// The metadata this build writes for a shard of `split`.
    pub fn new(generation: &GenSpec, split: Split) -> Self {
        ShardMetadata {
            generation: generation.clone(),
            generator_version: GeneratorVersion::CURRENT,
            schema_version: farm_schemas::SCHEMA_VERSION,
            split,
        }
    }

    /// The string map shards store. `extraction_model` and `load_share_margin` repeat the
    /// spec's own fields so a reader of the metadata alone sees how labels were made.
    pub fn to_map(&self) -> Result<BTreeMap<String, String>> {
        let label = &self.generation.label;
        Ok(BTreeMap::from([
            ("job_spec".to_string(), generation_json(&self.generation)?),
            (
                "generator_version".to_string(),
                self.generator_version.as_str().to_string(),
            ),
            (
                "schema_version".to_string(),
                self.schema_version.to_string(),
            ),
            ("split".to_string(), self.split.as_str().to_string()),
            (
                "extraction_model".to_string(),
                label.extraction.model.as_str().to_string(),
            ),
            (
                "load_share_margin".to_string(),
                label.load_share.margin.to_string(),
            ),
        ]))
    }

    /// Reads the map back ([`ShardMetadata::to_map`]'s inverse): every key present, the spec
    /// upgraded from its version, the repeated fields agreeing with it.
    pub fn from_map(map: &BTreeMap<String, String>) -> Result<Self> {
        let get = |key: &str| {
            map.get(key)
                .map(String::as_str)
                .ok_or_else(|| bad(key, "missing"))
        };
        if let Some(extra) = map.keys().find(|k| !KEYS.contains(&k.as_str())) {
            return Err(bad(extra, "unknown key"));
        }
        let generator_version = GeneratorVersion::parse(get("generator_version")?)?;
        let json: serde_json::Value =
            serde_json::from_str(get("job_spec")?).map_err(|e| bad("job_spec", e.to_string()))?;
        let generation = StoredGeneration {
            version: generator_version,
            json,
        }
        .upgrade()?;
        let schema_version = get("schema_version")?
            .parse()
            .map_err(|_| bad("schema_version", "expected an integer"))?;
        let split = Split::ALL
            .into_iter()
            .find(|s| s.as_str() == get("split").unwrap_or(""))
            .ok_or_else(|| bad("split", "expected train, val or test"))?;
        let label = &generation.label;
        if get("extraction_model")? != label.extraction.model.as_str() {
            return Err(bad("extraction_model", "disagrees with job_spec"));
        }
        let margin: f64 = get("load_share_margin")?
            .parse()
            .map_err(|_| bad("load_share_margin", "expected a number"))?;
        if margin != label.load_share.margin {
            return Err(bad("load_share_margin", "disagrees with job_spec"));
        }
        Ok(ShardMetadata {
            generation,
            generator_version,
            schema_version,
            split,
        })
    }
}

/// The generation spec as shards and the manifest record it (JSON).
pub fn generation_json(generation: &GenSpec) -> Result<String> {
    serde_json::to_string(generation).map_err(|e| PlanError::config("job_spec", e.to_string()))
}

/// Assembles the manifest (wall-clock time zeroed: the manifest is deterministic too).
pub fn manifest(
    generation: &GenSpec,
    splits: BTreeMap<String, SplitEntry>,
    summary: &Summary,
    gap_pp: f64,
    quarantined: Vec<String>,
) -> Result<Manifest> {
    let mut labelling = summary.clone();
    labelling.elapsed_s = 0.0;
    Ok(Manifest {
        format_version: FORMAT_VERSION,
        generator_version: GeneratorVersion::CURRENT.as_str().into(),
        extraction_model: generation.label.extraction.model.as_str().into(),
        schema_version: farm_schemas::SCHEMA_VERSION,
        job_spec: serde_json::to_value(generation)
            .map_err(|e| PlanError::config("job_spec", e.to_string()))?,
        total_scenarios: splits.values().map(|s| s.scenarios).sum(),
        total_positives: splits.values().map(|s| s.positives).sum(),
        splits,
        labelling: serde_json::to_value(&labelling)
            .map_err(|e| PlanError::config("labelling", e.to_string()))?,
        max_stable_gap_pp: gap_pp,
        quarantined,
    })
}

/// The generation spec a manifest of any generator version records, at the current version
/// ([`manifest`]'s inverse for the spec).
pub fn manifest_generation(m: &Manifest) -> Result<GenSpec> {
    StoredGeneration {
        version: GeneratorVersion::parse(&m.generator_version)?,
        json: m.job_spec.clone(),
    }
    .upgrade()
}

#[cfg(test)]
mod tests {
    use super::*;
    use farm_schemas::ExtractionModel;

    #[test]
    fn shard_metadata_round_trips_and_names_how_labels_were_made() {
        for model in [ExtractionModel::Kinematic, ExtractionModel::Pull] {
            let mut g = crate::Preset::Smoke.spec();
            g.label = crate::LabelConfig::for_model(model);
            let meta = ShardMetadata::new(&g, Split::Val);
            let map = meta.to_map().unwrap();
            assert_eq!(map["extraction_model"], model.as_str());
            assert_eq!(ShardMetadata::from_map(&map).unwrap(), meta);
        }
        let g = crate::Preset::Smoke.spec();
        let map = ShardMetadata::new(&g, Split::Train).to_map().unwrap();
        assert_eq!(map["load_share_margin"], "0.3");
        let mut lying = map.clone();
        lying.insert("extraction_model".into(), "pull".into());
        let e = ShardMetadata::from_map(&lying).unwrap_err().to_string();
        assert!(e.contains("metadata.extraction_model"), "{e}");
        let mut short = map.clone();
        short.remove("split");
        assert!(ShardMetadata::from_map(&short)
            .unwrap_err()
            .to_string()
            .contains("metadata.split"));
    }

    #[test]
    fn the_manifest_records_the_resolved_spec_and_reads_it_back() {
        let g = crate::Preset::Smoke.spec();
        let m = manifest(&g, BTreeMap::new(), &Summary::default(), 0.0, Vec::new()).unwrap();
        assert_eq!(m.extraction_model, "kinematic");
        assert_eq!(manifest_generation(&m).unwrap(), g);
    }
}
