//! Every earlier generator version, in one place: a generation spec stored by any of them (a
//! coordinator's job row, a manifest's `job_spec`, a shard's `job_spec` metadata) is read as a
//! [`StoredGeneration`] and brought to the current version by its one
//! [`StoredGeneration::upgrade`]. Two kinds of field can be missing from an older spec:
//! - a field whose absence *meant* something — the extraction model (version 2), contact
//!   recycling (3), the load-share margin (4), the speed techniques and the prediction
//!   distance (6), the referee's use of the rule (7), a deletion's own step and rest test (8) —
//!   gets the value the versions before it labelled with
//!   ([`GeneratorVersion::added_fields`]);
//! - any other field was added without changing what an older spec labelled (a check that was
//!   off, a setting at its then value) and gets its current default.
//!
//! A spec of the current version is read as written, with no field filled in.

use serde_json::{Map, Value};

use crate::config::{LabelConfig, PhysicsConfig};
use crate::error::{PlanError, Result};
use crate::spec::{GenSpec, NoiseConfig};

/// A generator version (ARCHITECTURE.md, "Pinned outputs").
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum GeneratorVersion {
    /// `0.1.0`: the crate version, before the data had its own; labelled with the gripper.
    V0_1,
    /// `2`: the extraction models named, `kinematic` the default.
    V2,
    /// `3`: Rapier's contact recycling off.
    V3,
    /// `4`: the load-share rule on by default for `kinematic`.
    V4,
    /// `5`: the label ensemble (`p_safe`) in specs and in the `Scenario` message.
    V5,
    /// `6`: the labeller's speed techniques (`label.speed`) on by default.
    V6,
    /// `7`: the referee judges by displacement alone (`label.cross_check_rule` off), its blocks
    /// convex meshes (`label.cross_check_meshes`).
    V7,
    /// `8`: a deletion steps at 5 ms (`label.deletion_step_s`) and its rest test allows 20 times
    /// the settle thresholds (`label.deletion_rest_scale`).
    V8,
}

impl GeneratorVersion {
    /// The version this build writes.
    pub const CURRENT: GeneratorVersion = GeneratorVersion::V8;
    /// Every version, oldest first.
    pub const ALL: [GeneratorVersion; 8] = [
        GeneratorVersion::V0_1,
        GeneratorVersion::V2,
        GeneratorVersion::V3,
        GeneratorVersion::V4,
        GeneratorVersion::V5,
        GeneratorVersion::V6,
        GeneratorVersion::V7,
        GeneratorVersion::V8,
    ];

    /// The name shards, manifests and stored specs write.
    pub const fn as_str(self) -> &'static str {
        match self {
            GeneratorVersion::V0_1 => "0.1.0",
            GeneratorVersion::V2 => "2",
            GeneratorVersion::V3 => "3",
            GeneratorVersion::V4 => "4",
            GeneratorVersion::V5 => "5",
            GeneratorVersion::V6 => "6",
            GeneratorVersion::V7 => "7",
            GeneratorVersion::V8 => "8",
        }
    }

    /// Looks a version up by its name.
    pub fn parse(name: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|v| v.as_str() == name)
            .ok_or_else(|| {
                PlanError::config(
                    "generator_version",
                    format!(
                        "unknown generator version {name:?}; this build reads {}",
                        Self::ALL.map(|v| v.as_str()).join(", ")
                    ),
                )
            })
    }

    /// The fields this version added to a generation spec, with the value every earlier
    /// version labelled with (the field's absence meant it); none for the first version.
    pub fn added_fields(self) -> Vec<(&'static str, &'static str, Value)> {
        let one = |section, key, value| vec![(section, key, value)];
        match self {
            GeneratorVersion::V0_1 => Vec::new(),
            // Before the models were named every extraction used the gripper: the one legacy
            // value, which a manifest without the field reads back too.
            GeneratorVersion::V2 => one(
                "label",
                "extraction",
                Value::from(farm_schemas::ExtractionModel::LEGACY.as_str()),
            ),
            // Rapier's default, which every earlier version ran with.
            GeneratorVersion::V3 => one("physics", "contact_recycling", Value::Bool(true)),
            // The rule did not exist: no label was judged by it.
            GeneratorVersion::V4 => one("label", "load_share_margin", Value::from(0.0)),
            // No ensemble ran: every label was the nominal one alone. (Off is not written, so
            // an unversioned spec without it reads as version 4 — which it labels like.)
            GeneratorVersion::V5 => one("label", "ensemble", serde_json::json!({ "rollouts": 0 })),
            // Every experiment ran its whole window with every block free, and Rapier made
            // speculative contacts 20 mm out (its default).
            GeneratorVersion::V6 => vec![
                (
                    "label",
                    "speed",
                    serde_json::json!({
                        "rest_stop": false,
                        "freeze_unreached": false,
                        "stop_when_decided": false,
                    }),
                ),
                ("physics", "prediction_distance_m", Value::from(0.02)),
            ],
            // The referee applied the labeller's rule to its own shares (where the rule was on)
            // and collided its blocks as MuJoCo boxes.
            GeneratorVersion::V7 => vec![
                ("label", "cross_check_rule", Value::Bool(true)),
                ("label", "cross_check_meshes", Value::Bool(false)),
            ],
            // A deletion stepped at the physics step and rested at the settle thresholds.
            GeneratorVersion::V8 => vec![
                ("label", "deletion_step_s", Value::from(0.0)),
                ("label", "deletion_rest_scale", Value::from(1.0)),
            ],
        }
    }
}

/// A generation spec as some generator version wrote it (JSON, or TOML turned into JSON).
#[derive(Debug, Clone, PartialEq)]
pub struct StoredGeneration {
    /// The version that wrote it.
    pub version: GeneratorVersion,
    /// The spec as written.
    pub json: Value,
}

fn has(json: &Value, section: &str, key: &str) -> bool {
    json.get(section).and_then(|s| s.get(key)).is_some()
}

impl StoredGeneration {
    /// A spec stored without its version (job rows written before stored specs named one):
    /// the version is the newest whose added fields it has, since each version wrote all of
    /// its own.
    pub fn unversioned(json: Value) -> Self {
        let version = GeneratorVersion::ALL
            .into_iter()
            .take_while(|v| {
                v.added_fields()
                    .iter()
                    .all(|(section, key, _)| has(&json, section, key))
            })
            .last()
            .unwrap_or(GeneratorVersion::V0_1);
        StoredGeneration { version, json }
    }

    /// The spec as the current version writes it, still as JSON.
    pub fn upgraded_json(self) -> Result<Value> {
        let mut json = self.json;
        let Some(root) = json.as_object_mut() else {
            return Err(PlanError::config("generation", "expected a table"));
        };
        if self.version == GeneratorVersion::CURRENT {
            return Ok(json);
        }
        let mut fill = |section: &str, defaults: Map<String, Value>| {
            let slot = root
                .entry(section)
                .or_insert_with(|| Value::Object(Map::new()));
            if let Some(t) = slot.as_object_mut() {
                for (k, v) in defaults {
                    t.entry(k).or_insert(v);
                }
            }
        };
        for later in GeneratorVersion::ALL
            .into_iter()
            .filter(|v| *v > self.version)
        {
            for (section, key, value) in later.added_fields() {
                fill(section, Map::from_iter([(key.to_string(), value)]));
            }
        }
        for (section, defaults) in [
            ("physics", serde_json::to_value(PhysicsConfig::default())),
            ("label", serde_json::to_value(LabelConfig::default())),
            ("noise", serde_json::to_value(NoiseConfig::default())),
        ] {
            if let Ok(Value::Object(defaults)) = defaults {
                fill(section, defaults);
            }
        }
        Ok(json)
    }

    /// The spec brought to the current version, its zeros that stand for another setting
    /// resolved ([`GenSpec::resolve_steps`]).
    pub fn upgrade(self) -> Result<GenSpec> {
        let json = self.upgraded_json()?;
        let mut spec: GenSpec = serde_path_to_error::deserialize(json).map_err(|e| {
            PlanError::config(&format!("generation.{}", e.path()), e.inner().to_string())
        })?;
        spec.resolve_steps();
        Ok(spec)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_current_version_is_the_one_data_names() {
        assert_eq!(GeneratorVersion::CURRENT.as_str(), crate::GENERATOR_VERSION);
        for v in GeneratorVersion::ALL {
            assert_eq!(GeneratorVersion::parse(v.as_str()).unwrap(), v);
        }
        let e = GeneratorVersion::parse("9").unwrap_err().to_string();
        assert!(
            e.contains("generator_version") && e.contains("\"9\""),
            "{e}"
        );
    }

    #[test]
    fn a_current_spec_is_unchanged_by_its_upgrade() {
        let mut spec = crate::Preset::Smoke.spec();
        spec.label.ensemble.rollouts = 3;
        let json = serde_json::to_value(&spec).unwrap();
        let stored = StoredGeneration::unversioned(json.clone());
        assert_eq!(stored.version, GeneratorVersion::CURRENT);
        assert_eq!(stored.clone().upgraded_json().unwrap(), json);
        assert_eq!(stored.upgrade().unwrap(), spec);
        // With the ensemble off (not written) it reads as version 4, which labels alike.
        let off = crate::Preset::Smoke.spec();
        let stored = StoredGeneration::unversioned(serde_json::to_value(&off).unwrap());
        assert_eq!(stored.version, GeneratorVersion::V4);
        assert_eq!(stored.upgrade().unwrap(), off);
    }
}
