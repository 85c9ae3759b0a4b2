//! Scenes, label records and scene outcomes on the wire, every optional field kept optional.
//! A label record is the farm.v1 messages shards carry, through `farm_schemas::convert` (the one
//! converter), with what the checks measured beside them.

use farm_plan::shard_plan::ShardScene;
use farm_plan::split::Split;
use farm_plan::SceneOutcome;
use farm_schemas::convert::{
    agnostic_from_pb, agnostic_to_pb, array, cross_check_from_pb, cross_check_to_pb,
    direction_label_to_pb, direction_labels_from_pb, key_to_pb, kind_from_pb, model_from_pb,
    model_to_pb,
};
use farm_schemas::pb::{farm as data, rpc};
use farm_schemas::{Block, RejectReason, ScenarioLabel, Scene, SceneId, SceneKey, SkillLabels};

use super::{bad, need, schema, SOURCE};
use crate::error::Result;

fn key_from_pb(k: &Option<data::SceneKey>, field: &str) -> Result<SceneKey> {
    let k = need(k, field)?;
    Ok(SceneKey {
        kind: kind_from_pb(SOURCE, &format!("{field}.kind"), k.kind).map_err(schema)?,
        param: k.param,
        ordinal: k.ordinal,
    })
}

fn scene_to_pb(s: &Scene) -> rpc::Scene {
    rpc::Scene {
        id: s.id.0,
        key: Some(key_to_pb(s.key)),
        name: s.name.clone(),
        blocks: s
            .blocks
            .iter()
            .map(|b| rpc::Block {
                size: b.size.to_vec(),
                position: b.position.to_vec(),
                quaternion: b.quaternion.to_vec(),
                mass_kg: b.mass,
                friction: b.friction,
            })
            .collect(),
    }
}

fn scene_from_pb(s: &Option<rpc::Scene>, field: &str) -> Result<Scene> {
    let s = need(s, field)?;
    let mut blocks = Vec::with_capacity(s.blocks.len());
    for (i, b) in s.blocks.iter().enumerate() {
        let f = |name: &str| format!("{field}.blocks[{i}].{name}");
        blocks.push(Block {
            size: array(SOURCE, &f("size"), &b.size).map_err(schema)?,
            position: array(SOURCE, &f("position"), &b.position).map_err(schema)?,
            quaternion: array(SOURCE, &f("quaternion"), &b.quaternion).map_err(schema)?,
            mass: b.mass_kg,
            friction: b.friction,
        });
    }
    Ok(Scene {
        id: SceneId(s.id),
        key: key_from_pb(&s.key, &format!("{field}.key"))?,
        name: s.name.clone(),
        blocks,
    })
}

fn skewed_to_pb(v: Option<[f64; 2]>) -> Vec<f64> {
    v.map(|d| d.to_vec()).unwrap_or_default()
}

fn skewed_from_pb(v: &[f64], field: &str) -> Result<Option<[f64; 2]>> {
    if v.is_empty() {
        return Ok(None);
    }
    array(SOURCE, field, v).map(Some).map_err(schema)
}

fn checks_to_pb(skewed: Option<[f64; 2]>, load_share: Option<f64>) -> rpc::PullChecks {
    rpc::PullChecks {
        skewed_displacement_m: skewed_to_pb(skewed),
        load_share,
    }
}

/// The farm.v1 messages of a label (the one converter, shared with shards), with the checks'
/// details beside them.
fn label_record_to_pb(l: &ScenarioLabel) -> rpc::ScenarioLabel {
    let directions = l.skill.iter().flat_map(|s| &s.directions);
    rpc::ScenarioLabel {
        scene: l.scene.0,
        key: Some(key_to_pb(l.key)),
        name: l.name.clone(),
        target: l.target,
        num_blocks: l.num_blocks,
        agnostic: Some(agnostic_to_pb(&l.agnostic)),
        extraction: model_to_pb(l.extraction) as i32,
        skill: l.skill.is_some(),
        directions: directions.clone().map(direction_label_to_pb).collect(),
        outcome_checks: directions
            .flat_map(|d| &d.outcomes)
            .map(|o| checks_to_pb(o.skewed_displacement_m, o.load_share))
            .collect(),
        cross_check: l.cross_check.as_ref().map(cross_check_to_pb),
        cross_check_checks: l
            .cross_check
            .iter()
            .flat_map(|c| &c.directions)
            .map(|o| checks_to_pb(o.skewed_displacement_m, o.load_share))
            .collect(),
    }
}

/// One pull's checks: the friction-skew displacements and the load share.
type Checks = (Option<[f64; 2]>, Option<f64>);

/// The checks' details of `n` items, one each, or a protocol error naming `field`.
fn checks_from_pb(checks: &[rpc::PullChecks], n: usize, field: &str) -> Result<Vec<Checks>> {
    if checks.len() != n {
        return Err(bad(
            field,
            format!("expected {n}, one per pull, got {}", checks.len()),
        ));
    }
    checks
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let skewed = skewed_from_pb(
                &c.skewed_displacement_m,
                &format!("{field}[{i}].skewed_displacement_m"),
            )?;
            Ok((skewed, c.load_share))
        })
        .collect()
}

fn label_record_from_pb(l: &rpc::ScenarioLabel, field: &str) -> Result<ScenarioLabel> {
    let a = need(&l.agnostic, &format!("{field}.agnostic"))?;
    let mut directions =
        direction_labels_from_pb(SOURCE, &format!("{field}.directions"), &l.directions)
            .map_err(schema)?;
    if !l.skill && !directions.is_empty() {
        return Err(bad(
            &format!("{field}.directions"),
            "directional labels on a scenario without skill labels",
        ));
    }
    let n = directions.iter().map(|d| d.outcomes.len()).sum();
    let checks = checks_from_pb(&l.outcome_checks, n, &format!("{field}.outcome_checks"))?;
    let outcomes = directions.iter_mut().flat_map(|d| &mut d.outcomes);
    for (o, (skewed, share)) in outcomes.zip(checks) {
        o.skewed_displacement_m = skewed;
        o.load_share = share;
    }
    let cross_check = match &l.cross_check {
        None => {
            checks_from_pb(
                &l.cross_check_checks,
                0,
                &format!("{field}.cross_check_checks"),
            )?;
            None
        }
        Some(c) => {
            let mut c =
                cross_check_from_pb(SOURCE, &format!("{field}.cross_check"), c).map_err(schema)?;
            let n = c.directions.len();
            let checks = checks_from_pb(
                &l.cross_check_checks,
                n,
                &format!("{field}.cross_check_checks"),
            )?;
            for (o, (skewed, share)) in c.directions.iter_mut().zip(checks) {
                o.skewed_displacement_m = skewed;
                o.load_share = share;
            }
            Some(c)
        }
    };
    if l.extraction == data::ExtractionModel::Unspecified as i32 {
        return Err(bad(&format!("{field}.extraction"), "missing"));
    }
    Ok(ScenarioLabel {
        scene: SceneId(l.scene),
        key: key_from_pb(&l.key, &format!("{field}.key"))?,
        name: l.name.clone(),
        target: l.target,
        num_blocks: l.num_blocks,
        agnostic: agnostic_from_pb(a),
        skill: l.skill.then_some(SkillLabels { directions }),
        extraction: model_from_pb(SOURCE, &format!("{field}.extraction"), l.extraction)
            .map_err(schema)?,
        cross_check,
    })
}

fn reason_to_pb(r: &RejectReason) -> rpc::RejectReason {
    use rpc::reject_reason as rr;
    let reason = match r {
        RejectReason::NotSettled {
            max_speed_mps,
            max_spin_radps,
        } => rr::Reason::NotSettled(rr::NotSettled {
            max_speed_mps: *max_speed_mps,
            max_spin_radps: *max_spin_radps,
        }),
        RejectReason::Drifted { max_drift_m } => rr::Reason::Drifted(rr::Drifted {
            max_drift_m: *max_drift_m,
        }),
        RejectReason::NoBlocks => rr::Reason::NoBlocks(rr::NoBlocks {}),
        RejectReason::PhysicsBlowUp => rr::Reason::PhysicsBlowUp(rr::PhysicsBlowUp {}),
    };
    rpc::RejectReason {
        reason: Some(reason),
    }
}

fn reason_from_pb(r: &Option<rpc::RejectReason>, field: &str) -> Result<RejectReason> {
    use rpc::reject_reason as rr;
    match need(r, field)?.reason.as_ref() {
        Some(rr::Reason::NotSettled(n)) => Ok(RejectReason::NotSettled {
            max_speed_mps: n.max_speed_mps,
            max_spin_radps: n.max_spin_radps,
        }),
        Some(rr::Reason::Drifted(d)) => Ok(RejectReason::Drifted {
            max_drift_m: d.max_drift_m,
        }),
        Some(rr::Reason::NoBlocks(_)) => Ok(RejectReason::NoBlocks),
        Some(rr::Reason::PhysicsBlowUp(_)) => Ok(RejectReason::PhysicsBlowUp),
        None => Err(bad(field, "missing")),
    }
}

pub(super) fn outcome_to_pb(o: &SceneOutcome) -> rpc::SceneOutcome {
    use rpc::scene_outcome as so;
    let outcome = match o {
        SceneOutcome::Labelled {
            scene,
            settle_steps,
            scenarios,
        } => so::Outcome::Labelled(so::Labelled {
            scene: Some(scene_to_pb(scene)),
            settle_steps: *settle_steps as u64,
            scenarios: scenarios.iter().map(label_record_to_pb).collect(),
        }),
        SceneOutcome::Rejected { id, key, reason } => so::Outcome::Rejected(so::Rejected {
            id: id.0,
            key: Some(key_to_pb(*key)),
            reason: Some(reason_to_pb(reason)),
        }),
    };
    rpc::SceneOutcome {
        outcome: Some(outcome),
    }
}

pub(super) fn outcome_from_pb(o: &rpc::SceneOutcome, field: &str) -> Result<SceneOutcome> {
    use rpc::scene_outcome as so;
    match o.outcome.as_ref() {
        Some(so::Outcome::Labelled(l)) => {
            let mut scenarios = Vec::with_capacity(l.scenarios.len());
            for (i, s) in l.scenarios.iter().enumerate() {
                scenarios.push(label_record_from_pb(s, &format!("{field}.scenarios[{i}]"))?);
            }
            Ok(SceneOutcome::Labelled {
                scene: scene_from_pb(&l.scene, &format!("{field}.scene"))?,
                settle_steps: usize::try_from(l.settle_steps)
                    .map_err(|_| bad(&format!("{field}.settle_steps"), "out of range"))?,
                scenarios,
            })
        }
        Some(so::Outcome::Rejected(r)) => Ok(SceneOutcome::Rejected {
            id: SceneId(r.id),
            key: key_from_pb(&r.key, &format!("{field}.key"))?,
            reason: reason_from_pb(&r.reason, &format!("{field}.reason"))?,
        }),
        None => Err(bad(field, "missing")),
    }
}

pub(super) fn split_to_pb(s: Split) -> data::Split {
    farm_plan::shard_plan::pb_split(s)
}

pub(super) fn split_from_pb(v: i32, field: &str) -> Result<Split> {
    match data::Split::try_from(v) {
        Ok(data::Split::Train) => Ok(Split::Train),
        Ok(data::Split::Val) => Ok(Split::Val),
        Ok(data::Split::Test) => Ok(Split::Test),
        _ => Err(bad(field, format!("unknown split {v}"))),
    }
}

pub(super) fn shard_scene_to_pb(s: &ShardScene) -> rpc::ShardScene {
    rpc::ShardScene {
        scene: Some(scene_to_pb(&s.scene)),
        labels: s.labels.iter().map(label_record_to_pb).collect(),
    }
}

pub(super) fn shard_scene_from_pb(s: &rpc::ShardScene, field: &str) -> Result<ShardScene> {
    let mut labels = Vec::with_capacity(s.labels.len());
    for (i, l) in s.labels.iter().enumerate() {
        labels.push(label_record_from_pb(l, &format!("{field}.labels[{i}]"))?);
    }
    Ok(ShardScene {
        scene: scene_from_pb(&s.scene, &format!("{field}.scene"))?,
        labels,
    })
}
