//! Assembling `manifest.json` (the type and its atomic write are `farm_dataset`'s).

use std::collections::BTreeMap;

use farm_dataset::{Manifest, SplitEntry, FORMAT_VERSION};

use crate::summary::Summary;

/// Assembles the manifest (wall-clock time zeroed: the manifest is deterministic too).
pub fn assemble(
    spec_json: &str,
    splits: BTreeMap<String, SplitEntry>,
    summary: &Summary,
    gap_pp: f64,
    quarantined: Vec<String>,
) -> Manifest {
    let mut labelling = summary.clone();
    labelling.elapsed_s = 0.0;
    Manifest {
        format_version: FORMAT_VERSION,
        generator_version: crate::GENERATOR_VERSION.into(),
        extraction_model: crate::dataset::extraction_model(spec_json).as_str().into(),
        schema_version: farm_schemas::SCHEMA_VERSION,
        job_spec: serde_json::from_str(spec_json)
            .unwrap_or_else(|_| serde_json::Value::String(spec_json.to_string())),
        total_scenarios: splits.values().map(|s| s.scenarios).sum(),
        total_positives: splits.values().map(|s| s.positives).sum(),
        splits,
        labelling: serde_json::to_value(&labelling).unwrap_or(serde_json::Value::Null),
        max_stable_gap_pp: gap_pp,
        quarantined,
    }
}
