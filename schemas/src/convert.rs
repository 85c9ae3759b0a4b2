//! Between the Rust label types and the protobuf messages shards carry. Decoding validates
//! enums and array lengths and names the field at fault.

use crate::error::{Result, SchemaError};
use crate::ids::SceneKind;
use crate::label::{
    AgnosticLabel, CrossCheck, CrossCheckOutcome, Direction, DirectionLabel, ExtractionModel,
    ExtractionOutcome, Friction, ScenarioLabel, SkillLabels,
};
use crate::pb::farm as pb;
use crate::scene::{Block, Scene};
use crate::{SceneId, SceneKey};

/// The protobuf value (shards and the coordinator protocol share the enums).
pub fn kind_to_pb(k: SceneKind) -> pb::SceneKind {
    match k {
        SceneKind::Tower => pb::SceneKind::Tower,
        SceneKind::Clutter => pb::SceneKind::Clutter,
        SceneKind::Jenga => pb::SceneKind::Jenga,
        SceneKind::Explicit => pb::SceneKind::Explicit,
    }
}

/// The protobuf value (shards and the coordinator protocol share the enums).
pub fn direction_to_pb(d: Direction) -> pb::Direction {
    match d {
        Direction::Up => pb::Direction::Up,
        Direction::Fw => pb::Direction::Fw,
        Direction::Bk => pb::Direction::Bk,
        Direction::Lf => pb::Direction::Lf,
        Direction::Rt => pb::Direction::Rt,
    }
}

/// The protobuf value (shards and the coordinator protocol share the enums).
pub fn friction_to_pb(f: Friction) -> pb::Friction {
    match f {
        Friction::Low => pb::Friction::Low,
        Friction::Medium => pb::Friction::Medium,
        Friction::High => pb::Friction::High,
    }
}

/// The scenario message for `label` of `scene` (render fields left empty for the writer).
pub fn scenario_to_pb(label: &ScenarioLabel, scene: &Scene) -> pb::Scenario {
    pb::Scenario {
        scene_id: label.scene.0,
        key: Some(key_to_pb(label.key)),
        name: label.name.clone().unwrap_or_default(),
        target: label.target,
        blocks: scene
            .blocks
            .iter()
            .map(|b| pb::Block {
                size: b.size.to_vec(),
                position: b.position.to_vec(),
                quaternion: b.quaternion.to_vec(),
                mass_kg: b.mass_kg(),
                friction: b.friction.unwrap_or(0.0),
            })
            .collect(),
        agnostic: Some(agnostic_to_pb(&label.agnostic)),
        directions: label
            .skill
            .iter()
            .flat_map(|s| &s.directions)
            .map(direction_label_to_pb)
            .collect(),
        extraction: model_to_pb(label.extraction) as i32,
        cross_check: label.cross_check.as_ref().map(cross_check_to_pb),
        ..Default::default()
    }
}

/// A direction's labels as shards and the coordinator protocol carry them (the checks'
/// details, which a shard does not keep, travel beside them on the wire).
pub fn direction_label_to_pb(d: &DirectionLabel) -> pb::DirectionLabel {
    pb::DirectionLabel {
        direction: direction_to_pb(d.direction) as i32,
        outcomes: d
            .outcomes
            .iter()
            .map(|o| pb::ExtractionOutcome {
                friction: friction_to_pb(o.friction) as i32,
                mu: o.mu,
                safe: o.safe,
                max_displacement_m: o.max_displacement_m,
                effect: o.effect.clone(),
                borderline: o.borderline,
                p_safe: o.p_safe,
            })
            .collect(),
        continuous: d.continuous,
    }
}

/// The referee's verdicts as shards and the coordinator protocol carry them.
pub fn cross_check_to_pb(c: &CrossCheck) -> pb::CrossCheck {
    pb::CrossCheck {
        engine: c.engine.clone(),
        agnostic_stable: c.agnostic_stable,
        agnostic_max_displacement_m: c.agnostic_max_displacement_m,
        agnostic_agrees: c.agnostic_agrees,
        directions: c
            .directions
            .iter()
            .map(|o| pb::CrossCheckOutcome {
                direction: direction_to_pb(o.direction) as i32,
                friction: friction_to_pb(o.friction) as i32,
                safe: o.safe,
                max_displacement_m: o.max_displacement_m,
                agrees: o.agrees,
            })
            .collect(),
    }
}

/// Directions from their messages; `field` prefixes the field named in an error (e.g.
/// `directions`). The checks' details are unset (a shard does not keep them).
pub fn direction_labels_from_pb(
    source: &str,
    field: &str,
    ds: &[pb::DirectionLabel],
) -> Result<Vec<DirectionLabel>> {
    let mut directions = Vec::with_capacity(ds.len());
    for (i, d) in ds.iter().enumerate() {
        let direction = direction_from_pb(source, &format!("{field}[{i}].direction"), d.direction)?;
        let mut outcomes = Vec::with_capacity(d.outcomes.len());
        for (j, o) in d.outcomes.iter().enumerate() {
            let friction = friction_from_pb(
                source,
                &format!("{field}[{i}].outcomes[{j}].friction"),
                o.friction,
            )?;
            outcomes.push(ExtractionOutcome {
                friction,
                mu: o.mu,
                safe: o.safe,
                max_displacement_m: o.max_displacement_m,
                effect: o.effect.clone(),
                borderline: o.borderline,
                skewed_displacement_m: None,
                load_share: None,
                p_safe: o.p_safe,
            });
        }
        directions.push(DirectionLabel {
            direction,
            outcomes,
            continuous: d.continuous,
        });
    }
    Ok(directions)
}

/// The referee's verdicts from their message; `field` prefixes the field named in an error.
/// The checks' details are unset.
pub fn cross_check_from_pb(source: &str, field: &str, c: &pb::CrossCheck) -> Result<CrossCheck> {
    let mut directions = Vec::with_capacity(c.directions.len());
    for (i, o) in c.directions.iter().enumerate() {
        directions.push(CrossCheckOutcome {
            direction: direction_from_pb(
                source,
                &format!("{field}.directions[{i}].direction"),
                o.direction,
            )?,
            friction: friction_from_pb(
                source,
                &format!("{field}.directions[{i}].friction"),
                o.friction,
            )?,
            safe: o.safe,
            max_displacement_m: o.max_displacement_m,
            agrees: o.agrees,
            skewed_displacement_m: None,
            load_share: None,
        });
    }
    Ok(CrossCheck {
        engine: c.engine.clone(),
        agnostic_stable: c.agnostic_stable,
        agnostic_max_displacement_m: c.agnostic_max_displacement_m,
        agnostic_agrees: c.agnostic_agrees,
        directions,
    })
}

/// The protobuf value (shards and the coordinator protocol share the enums).
pub fn model_to_pb(m: ExtractionModel) -> pb::ExtractionModel {
    match m {
        ExtractionModel::Gripper => pb::ExtractionModel::Gripper,
        ExtractionModel::Pull => pb::ExtractionModel::Pull,
        ExtractionModel::Kinematic => pb::ExtractionModel::Kinematic,
    }
}

/// From the protobuf value; an unset or unknown one is an error naming `field` of `source`.
pub fn direction_from_pb(source: &str, field: &str, v: i32) -> Result<Direction> {
    match pb::Direction::try_from(v) {
        Ok(pb::Direction::Up) => Ok(Direction::Up),
        Ok(pb::Direction::Fw) => Ok(Direction::Fw),
        Ok(pb::Direction::Bk) => Ok(Direction::Bk),
        Ok(pb::Direction::Lf) => Ok(Direction::Lf),
        Ok(pb::Direction::Rt) => Ok(Direction::Rt),
        _ => Err(bad(source, field, format!("unknown direction {v}"))),
    }
}

/// From the protobuf value; an unset or unknown one is an error naming `field` of `source`.
pub fn friction_from_pb(source: &str, field: &str, v: i32) -> Result<Friction> {
    match pb::Friction::try_from(v) {
        Ok(pb::Friction::Low) => Ok(Friction::Low),
        Ok(pb::Friction::Medium) => Ok(Friction::Medium),
        Ok(pb::Friction::High) => Ok(Friction::High),
        _ => Err(bad(source, field, format!("unknown friction {v}"))),
    }
}

fn bad(source: &str, field: &str, message: String) -> SchemaError {
    SchemaError::Invalid {
        path: source.to_string(),
        field: field.to_string(),
        message,
    }
}

/// A fixed-length array from a repeated field; a wrong length names `field` of `source`.
pub fn array<const N: usize>(source: &str, field: &str, v: &[f64]) -> Result<[f64; N]> {
    v.try_into().map_err(|_| {
        bad(
            source,
            field,
            format!("expected {N} numbers, got {}", v.len()),
        )
    })
}

/// A scene key's protobuf form (shards and the coordinator protocol share it).
pub fn key_to_pb(k: SceneKey) -> pb::SceneKey {
    pb::SceneKey {
        kind: kind_to_pb(k.kind) as i32,
        param: k.param,
        ordinal: k.ordinal,
    }
}

/// A deletion label's protobuf form; it carries every field, so both forms share it.
pub fn agnostic_to_pb(a: &AgnosticLabel) -> pb::AgnosticLabel {
    pb::AgnosticLabel {
        stable: a.stable,
        max_corner_displacement_m: a.max_corner_displacement_m,
        peak_dv_mps: a.peak_dv_mps,
        effect: a.effect.clone(),
        borderline: a.borderline,
        p_safe: a.p_safe,
    }
}

/// [`agnostic_to_pb`]'s inverse.
pub fn agnostic_from_pb(a: &pb::AgnosticLabel) -> AgnosticLabel {
    AgnosticLabel {
        stable: a.stable,
        max_corner_displacement_m: a.max_corner_displacement_m,
        peak_dv_mps: a.peak_dv_mps,
        effect: a.effect.clone(),
        borderline: a.borderline,
        p_safe: a.p_safe,
    }
}

/// From the protobuf value; an unset or unknown one is an error naming `field` of `source`.
pub fn kind_from_pb(source: &str, field: &str, v: i32) -> Result<SceneKind> {
    match pb::SceneKind::try_from(v) {
        Ok(pb::SceneKind::Tower) => Ok(SceneKind::Tower),
        Ok(pb::SceneKind::Clutter) => Ok(SceneKind::Clutter),
        Ok(pb::SceneKind::Jenga) => Ok(SceneKind::Jenga),
        Ok(pb::SceneKind::Explicit) => Ok(SceneKind::Explicit),
        _ => Err(bad(source, field, format!("unknown scene kind {v}"))),
    }
}

/// From the protobuf value. Unset reads as the gripper: shards written before the models were
/// named used it (`ExtractionModel::LEGACY`).
pub fn model_from_pb(source: &str, field: &str, v: i32) -> Result<ExtractionModel> {
    match pb::ExtractionModel::try_from(v) {
        Ok(pb::ExtractionModel::Gripper | pb::ExtractionModel::Unspecified) => {
            Ok(ExtractionModel::Gripper)
        }
        Ok(pb::ExtractionModel::Pull) => Ok(ExtractionModel::Pull),
        Ok(pb::ExtractionModel::Kinematic) => Ok(ExtractionModel::Kinematic),
        Err(_) => Err(bad(source, field, format!("unknown extraction model {v}"))),
    }
}

/// The label and scene blocks carried by a scenario message; `source` names the shard.
pub fn scenario_from_pb(source: &str, m: &pb::Scenario) -> Result<(ScenarioLabel, Vec<Block>)> {
    let key = m
        .key
        .as_ref()
        .ok_or_else(|| bad(source, "key", "missing".into()))?;
    let kind = kind_from_pb(source, "key.kind", key.kind)?;
    let mut blocks = Vec::with_capacity(m.blocks.len());
    for (i, b) in m.blocks.iter().enumerate() {
        blocks.push(Block {
            size: array(source, &format!("blocks[{i}].size"), &b.size)?,
            position: array(source, &format!("blocks[{i}].position"), &b.position)?,
            quaternion: array(source, &format!("blocks[{i}].quaternion"), &b.quaternion)?,
            mass: Some(b.mass_kg),
            friction: (b.friction > 0.0).then_some(b.friction),
        });
    }
    let a = m
        .agnostic
        .as_ref()
        .ok_or_else(|| bad(source, "agnostic", "missing".into()))?;
    let directions = direction_labels_from_pb(source, "directions", &m.directions)?;
    let label = ScenarioLabel {
        scene: SceneId(m.scene_id),
        key: SceneKey {
            kind,
            param: key.param,
            ordinal: key.ordinal,
        },
        name: (!m.name.is_empty()).then(|| m.name.clone()),
        target: m.target,
        num_blocks: m.blocks.len() as u32,
        agnostic: agnostic_from_pb(a),
        skill: (!directions.is_empty()).then_some(SkillLabels { directions }),
        extraction: model_from_pb(source, "extraction", m.extraction)?,
        cross_check: m
            .cross_check
            .as_ref()
            .map(|c| cross_check_from_pb(source, "cross_check", c))
            .transpose()?,
    };
    if label.target as usize >= blocks.len() {
        return Err(bad(
            source,
            "target",
            format!("block {} of {}", label.target, blocks.len()),
        ));
    }
    Ok((label, blocks))
}

#[cfg(test)]
mod tests {
    use super::*;
    use prost::Message;

    #[test]
    fn labels_round_trip_through_protobuf() {
        let scene = Scene {
            id: SceneId(4),
            key: SceneKey {
                kind: SceneKind::Jenga,
                param: 5,
                ordinal: 2,
            },
            name: Some("n".into()),
            blocks: vec![
                Block {
                    size: [0.075, 0.025, 0.015],
                    position: [0.0, 0.0, 0.0075],
                    quaternion: [1.0, 0.0, 0.0, 0.0],
                    mass: Some(0.014),
                    friction: None,
                },
                Block {
                    size: [0.075, 0.025, 0.015],
                    position: [0.0, 0.0, 0.0225],
                    quaternion: [0.0, 0.0, 0.0, 1.0],
                    mass: Some(0.02),
                    friction: Some(0.6),
                },
            ],
        };
        let label = ScenarioLabel {
            scene: scene.id,
            key: scene.key,
            name: scene.name.clone(),
            target: 0,
            num_blocks: 2,
            agnostic: AgnosticLabel {
                stable: false,
                max_corner_displacement_m: 0.015,
                peak_dv_mps: 0.2,
                effect: vec![1],
                borderline: true,
                p_safe: Some(0.25),
            },
            skill: Some(SkillLabels {
                directions: Direction::ALL
                    .iter()
                    .map(|&direction| DirectionLabel {
                        direction,
                        outcomes: Friction::ALL
                            .iter()
                            .map(|&friction| ExtractionOutcome {
                                friction,
                                mu: 0.5,
                                safe: friction == Friction::Low,
                                max_displacement_m: 0.01,
                                effect: vec![1],
                                borderline: friction == Friction::Medium,
                                skewed_displacement_m: None,
                                load_share: None,
                                p_safe: (friction == Friction::High).then_some(0.5),
                            })
                            .collect(),
                        continuous: 1.0 / 3.0,
                    })
                    .collect(),
            }),
            extraction: ExtractionModel::Pull,
            cross_check: Some(CrossCheck {
                engine: "mujoco test".into(),
                agnostic_stable: true,
                agnostic_max_displacement_m: 0.001,
                agnostic_agrees: false,
                directions: vec![CrossCheckOutcome {
                    direction: Direction::Lf,
                    friction: Friction::High,
                    safe: false,
                    max_displacement_m: 0.02,
                    agrees: true,
                    skewed_displacement_m: None,
                    load_share: None,
                }],
            }),
        };
        let bytes = scenario_to_pb(&label, &scene).encode_to_vec();
        let (back, blocks) =
            scenario_from_pb("x.mcap", &pb::Scenario::decode(bytes.as_slice()).unwrap()).unwrap();
        assert_eq!(back, label);
        assert_eq!(blocks, scene.blocks);
    }

    #[test]
    fn bad_messages_name_the_field() {
        let m = pb::Scenario {
            key: Some(pb::SceneKey {
                kind: 42,
                ..Default::default()
            }),
            ..Default::default()
        };
        let e = scenario_from_pb("s.mcap", &m).unwrap_err().to_string();
        assert!(e.contains("s.mcap") && e.contains("key.kind"), "{e}");
    }
}
