//! Every earlier generator version, in one place: a generation spec stored by any of them (a
//! coordinator's job row, a manifest's `job_spec`, a shard's `job_spec` metadata) is read as a
//! [`StoredGeneration`] and brought to the current version by its one
//! [`StoredGeneration::upgrade`]. Two kinds of field can be missing from an older spec:
//! - a field whose absence *meant* something — the extraction model (version 2), contact
//!   recycling (3), the load-share margin (4), the speed techniques and the prediction
//!   distance (6), the referee's use of the rule (7), a deletion's own step and rest test (8),
//!   the ensemble's margin draw, MuJoCo rollouts (10) and screen (11), the drag gate (12) —
//!   gets the value the versions before it labelled with
//!   ([`GeneratorVersion::added_fields`]);
//! - a label setting an older spec names flat (`label.deletion_step_s`) is moved into its
//!   experiment's group (`label.deletion.step_s`, version 9; [`LABEL_GROUPS`]), which is also
//!   how a job spec written in that grammar is read;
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
    /// `9`: the label settings grouped by experiment (`label.deletion`, `.extraction`,
    /// `.load_share`, `.referee`), and every key written, the ensemble off and the friction
    /// skew 0 included.
    V9,
    /// `10`: the label ensemble draws the load split (`label.ensemble.margin_spread`) and
    /// judges rollouts in a second engine (`label.ensemble.mujoco_rollouts`).
    V10,
    /// `11`: the label ensemble screens (`label.ensemble.screen_rollouts`): a label its first
    /// rollouts agree on is judged by those alone.
    V11,
    /// `12`: the load-share rule's drag gate (`label.load_share.min_drag_work_m`): a share at
    /// the cut drags a resting block only where the pull's friction work on it is enough.
    V12,
}

impl GeneratorVersion {
    /// The version this build writes.
    pub const CURRENT: GeneratorVersion = GeneratorVersion::V12;
    /// Every version, oldest first.
    pub const ALL: [GeneratorVersion; 12] = [
        GeneratorVersion::V0_1,
        GeneratorVersion::V2,
        GeneratorVersion::V3,
        GeneratorVersion::V4,
        GeneratorVersion::V5,
        GeneratorVersion::V6,
        GeneratorVersion::V7,
        GeneratorVersion::V8,
        GeneratorVersion::V9,
        GeneratorVersion::V10,
        GeneratorVersion::V11,
        GeneratorVersion::V12,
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
            GeneratorVersion::V9 => "9",
            GeneratorVersion::V10 => "10",
            GeneratorVersion::V11 => "11",
            GeneratorVersion::V12 => "12",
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
    /// version labelled with (the field's absence meant it); none for the first version. A key
    /// is a dotted path inside its section; before version 9 every label key was flat.
    pub fn added_fields(self) -> Vec<(&'static str, &'static str, Value)> {
        let one = |section, key, value| vec![(section, key, value)];
        match self {
            GeneratorVersion::V0_1 | GeneratorVersion::V9 => Vec::new(),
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
            // No ensemble ran: every label was the nominal one alone. (Versions 5–8 did not write
            // an ensemble that was off, so an unversioned spec without it reads as version 4,
            // which labels alike.)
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
            // Every rollout judged the load-share rule at the nominal margin, in Rapier alone.
            GeneratorVersion::V10 => vec![
                ("label", "ensemble.margin_spread", Value::from(0.0)),
                ("label", "ensemble.mujoco_rollouts", Value::from(0)),
            ],
            // Every rollout judged every label.
            GeneratorVersion::V11 => one("label", "ensemble.screen_rollouts", Value::from(0)),
            // The rule dragged every block at the cut, however short the pull's contact.
            GeneratorVersion::V12 => one("label", "load_share.min_drag_work_m", Value::from(0.0)),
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

/// The newest of the versions `candidates` admits, in order, whose added fields `json` all
/// has; `oldest` when even the first lacks one.
fn newest_with_fields(
    json: &Value,
    candidates: impl Fn(GeneratorVersion) -> bool,
    oldest: GeneratorVersion,
) -> GeneratorVersion {
    GeneratorVersion::ALL
        .into_iter()
        .filter(|v| candidates(*v))
        .take_while(|v| {
            v.added_fields()
                .iter()
                .all(|(section, key, _)| has(json, section, key))
        })
        .last()
        .unwrap_or(oldest)
}

fn has(json: &Value, section: &str, key: &str) -> bool {
    let mut v = json.get(section);
    for k in key.split('.') {
        v = v.and_then(|t| t.get(k));
    }
    v.is_some()
}

/// Where each flat label key of generator versions ≤ 8 lives from version 9 on: (flat key,
/// group, key in the group).
pub const LABEL_GROUPS: [(&str, &str, &str); 16] = [
    ("agnostic_duration_s", "deletion", "duration_s"),
    (
        "displacement_threshold_m",
        "deletion",
        "displacement_threshold_m",
    ),
    (
        "velocity_threshold_mps",
        "deletion",
        "velocity_threshold_mps",
    ),
    ("deletion_step_s", "deletion", "step_s"),
    ("deletion_rest_scale", "deletion", "rest_scale"),
    ("extraction", "extraction", "model"),
    ("skill_mode", "extraction", "skill_mode"),
    ("extraction_distance_m", "extraction", "distance_m"),
    ("extraction_accel_mps2", "extraction", "accel_mps2"),
    ("extraction_threshold_m", "extraction", "threshold_m"),
    ("frictions", "extraction", "frictions"),
    ("friction_skew", "extraction", "friction_skew"),
    ("load_share_margin", "load_share", "margin"),
    (
        "cross_check_scenes_per_param",
        "referee",
        "scenes_per_param",
    ),
    ("cross_check_rule", "referee", "rule"),
    ("cross_check_meshes", "referee", "meshes"),
];

/// Moves the flat label keys of a `label` table into their groups ([`LABEL_GROUPS`]); a key
/// already grouped, or a table with none of them, is left as it is. A string `extraction` is
/// the flat model name, an object the group. A setting named both ways is refused, naming
/// both.
pub fn group_label_keys(label: &mut Map<String, Value>) -> Result<()> {
    for (flat, group, key) in LABEL_GROUPS {
        if matches!(label.get(flat), Some(Value::Object(_)) | None) {
            continue;
        }
        let Some(v) = label.remove(flat) else {
            continue;
        };
        let slot = label
            .entry(group)
            .or_insert_with(|| Value::Object(Map::new()));
        let Some(t) = slot.as_object_mut() else {
            return Err(PlanError::config(
                &format!("label.{group}"),
                "expected a table",
            ));
        };
        if t.contains_key(key) {
            return Err(PlanError::config(
                &format!("label.{flat}"),
                format!("is label.{group}.{key}, which is also set; name it once"),
            ));
        }
        t.insert(key.to_string(), v);
    }
    Ok(())
}

/// Fills every key of `defaults` that `into` lacks, table by table.
fn fill_missing(into: &mut Map<String, Value>, defaults: Map<String, Value>) {
    for (k, v) in defaults {
        match (into.get_mut(&k), v) {
            (Some(Value::Object(have)), Value::Object(sub)) => fill_missing(have, sub),
            (Some(_), _) => {}
            (None, v) => {
                into.insert(k, v);
            }
        }
    }
}

/// Sets `section.path` (a dotted path) unless it is set.
fn fill_path(root: &mut Map<String, Value>, section: &str, path: &str, value: Value) {
    let mut table = root
        .entry(section)
        .or_insert_with(|| Value::Object(Map::new()));
    let mut keys = path.split('.').peekable();
    while let Some(k) = keys.next() {
        let Some(t) = table.as_object_mut() else {
            return;
        };
        if keys.peek().is_none() {
            t.entry(k).or_insert(value);
            return;
        }
        table = t.entry(k).or_insert_with(|| Value::Object(Map::new()));
    }
}

impl StoredGeneration {
    /// A spec stored without its version (job rows written before stored specs named one):
    /// the version is the newest whose added fields it has, since each version wrote all of
    /// its own.
    pub fn unversioned(json: Value) -> Self {
        // Version 9's mark is the grouped label layout rather than a new key.
        let version = if has(&json, "label", "deletion") {
            newest_with_fields(&json, |v| v > GeneratorVersion::V9, GeneratorVersion::V9)
        } else {
            newest_with_fields(&json, |v| v < GeneratorVersion::V9, GeneratorVersion::V0_1)
        };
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
        for later in GeneratorVersion::ALL
            .into_iter()
            .filter(|v| *v > self.version)
        {
            for (section, key, value) in later.added_fields() {
                fill_path(root, section, key, value);
            }
            if later == GeneratorVersion::V9 {
                if let Some(Value::Object(label)) = root.get_mut("label") {
                    group_label_keys(label)?;
                }
            }
        }
        for (section, defaults) in [
            ("physics", serde_json::to_value(PhysicsConfig::default())),
            ("label", serde_json::to_value(LabelConfig::default())),
            ("noise", serde_json::to_value(NoiseConfig::default())),
        ] {
            if let Ok(Value::Object(defaults)) = defaults {
                fill_missing(
                    root,
                    Map::from_iter([(section.to_string(), Value::Object(defaults))]),
                );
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
        let e = GeneratorVersion::parse("99").unwrap_err().to_string();
        assert!(
            e.contains("generator_version") && e.contains("\"99\""),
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
        // With the ensemble off it is written too, so the spec still reads as written.
        let mut off = crate::Preset::Smoke.spec();
        off.label.ensemble.rollouts = 0;
        let json = serde_json::to_value(&off).unwrap();
        assert_eq!(json["label"]["ensemble"]["rollouts"], 0);
        let stored = StoredGeneration::unversioned(json);
        assert_eq!(stored.version, GeneratorVersion::CURRENT);
        assert_eq!(stored.upgrade().unwrap(), off);
    }

    #[test]
    fn flat_label_keys_move_into_their_groups() {
        let mut label = serde_json::json!({
            "agnostic_duration_s": 0.5,
            "extraction": "pull",
            "load_share_margin": 0.1,
            "cross_check_meshes": false,
            "borderline_ratio": 3.0,
            "deletion": { "rest_scale": 10.0 },
        });
        let Value::Object(t) = &mut label else {
            unreachable!()
        };
        group_label_keys(t).unwrap();
        assert_eq!(
            label,
            serde_json::json!({
                "deletion": { "rest_scale": 10.0, "duration_s": 0.5 },
                "extraction": { "model": "pull" },
                "load_share": { "margin": 0.1 },
                "referee": { "meshes": false },
                "borderline_ratio": 3.0,
            })
        );
        // Every flat key has a place, and no two share one.
        let mut places: Vec<_> = LABEL_GROUPS.iter().map(|(_, g, k)| (*g, *k)).collect();
        places.sort_unstable();
        places.dedup();
        assert_eq!(places.len(), LABEL_GROUPS.len());
        // Named both ways, a setting is refused by both names.
        let mut twice =
            serde_json::json!({ "deletion_step_s": 0.004, "deletion": { "step_s": 0.003 } });
        let Value::Object(t) = &mut twice else {
            unreachable!()
        };
        let e = group_label_keys(t).unwrap_err().to_string();
        assert!(
            e.contains("label.deletion_step_s") && e.contains("label.deletion.step_s"),
            "{e}"
        );
    }
}
