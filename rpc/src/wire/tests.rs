//! Every field of a task document and a result survives the wire, bytes included; malformed
//! messages are refused with the field named.

use prost::Message;

use super::*;
use farm_plan::render_config::{Backend, RenderConfig};
use farm_plan::shard_plan::ShardScene;
use farm_plan::spec::GenSpec;
use farm_plan::split::Split;
use farm_plan::SceneOutcome;
use farm_schemas::{
    AgnosticLabel, Block, CrossCheck, CrossCheckOutcome, Direction, DirectionLabel,
    ExtractionModel, ExtractionOutcome, Friction, RejectReason, ScenarioLabel, Scene, SceneId,
    SceneKey, SceneKind, SkillLabels,
};

fn key(kind: SceneKind) -> SceneKey {
    SceneKey {
        kind,
        param: 3,
        ordinal: 7,
    }
}

fn scene() -> Scene {
    Scene {
        id: SceneId(12),
        key: key(SceneKind::Clutter),
        name: Some("pile".into()),
        blocks: vec![
            Block {
                size: [0.075, 0.025, 0.015],
                position: [0.0, 0.1, 0.0075],
                quaternion: [1.0, 0.0, 0.0, 0.0],
                mass: None,
                friction: Some(0.4),
            },
            Block {
                size: [0.05, 0.05, 0.05],
                position: [0.01, 0.0, 0.04],
                quaternion: [0.5, 0.5, 0.5, 0.5],
                mass: Some(0.1 + 0.2),
                friction: None,
            },
        ],
    }
}

fn label(target: u32) -> ScenarioLabel {
    let outcome = |friction, safe| ExtractionOutcome {
        friction,
        mu: 0.2,
        safe,
        max_displacement_m: 1.0 / 3.0,
        effect: vec![1],
        borderline: !safe,
        skewed_displacement_m: Some([0.001, 0.002]),
        load_share: Some(0.35),
        p_safe: safe.then_some(0.875),
    };
    ScenarioLabel {
        scene: SceneId(12),
        key: key(SceneKind::Clutter),
        name: Some("pile".into()),
        target,
        num_blocks: 2,
        agnostic: AgnosticLabel {
            stable: false,
            max_corner_displacement_m: 0.012,
            peak_dv_mps: 0.3,
            effect: vec![0, 1],
            borderline: true,
            p_safe: Some(0.125),
        },
        skill: Some(SkillLabels {
            directions: vec![DirectionLabel {
                direction: Direction::Lf,
                outcomes: vec![outcome(Friction::Low, true), outcome(Friction::High, false)],
                continuous: 2.0 / 3.0,
            }],
        }),
        extraction: ExtractionModel::Kinematic,
        cross_check: Some(CrossCheck {
            engine: "mujoco 3.17.0".into(),
            agnostic_stable: true,
            agnostic_max_displacement_m: 0.0001,
            agnostic_agrees: false,
            directions: vec![CrossCheckOutcome {
                direction: Direction::Up,
                friction: Friction::Medium,
                safe: true,
                max_displacement_m: 0.0,
                agrees: true,
                skewed_displacement_m: None,
                load_share: Some(0.1),
            }],
        }),
    }
}

fn generation() -> GenSpec {
    let mut g = farm_plan::Preset::Thesis.spec();
    g.seed = u64::MAX;
    g.noise.jenga_position_jitter_m = 0.001;
    g.label.referee.scenes_per_param = 2;
    g.label.extraction.frictions = [0.1, 0.2 + 0.1, 0.7];
    g.label.ensemble = farm_plan::config::EnsembleConfig {
        rollouts: 7,
        extent_tolerance_m: 0.000_35,
        friction_spread: 0.1 + 0.2,
        pose_offset_m: 0.000_15,
        margin_spread: 0.05 + 0.1,
        mujoco_rollouts: 3,
        screen_rollouts: 2,
    };
    g
}

fn through_bytes<M: Message + Default>(m: &M) -> M {
    M::decode(m.encode_to_vec().as_slice()).unwrap()
}

#[test]
fn task_documents_round_trip_field_for_field() {
    let docs = [
        TaskDoc::Label {
            generation: generation(),
            first: 40,
            count: 4,
        },
        TaskDoc::Shard {
            generation: farm_plan::Preset::Smoke.spec(),
            render: RenderConfig {
                backend: Backend::Egl,
                views: Some(4),
                camera_jitter_m: 0.002,
                ..RenderConfig::default()
            },
            tmp: Location::parse("s3://bucket/prefix/train/.shard-00001.mcap.a1f.tmp").unwrap(),
            task: ShardTask {
                split: Split::Val,
                index: 1,
                path: "val/shard-00001.mcap".into(),
                scenes: vec![ShardScene {
                    scene: scene(),
                    labels: vec![label(0), label(1)],
                }],
            },
        },
    ];
    for doc in docs {
        let lease = rpc::Lease {
            task: Some(task_to_pb(&doc)),
            ..rpc::Lease::default()
        };
        let back = through_bytes(&lease);
        assert_eq!(task_from_pb(back.task.as_ref()).unwrap(), doc);
    }
}

#[test]
fn results_round_trip_field_for_field() {
    let results = [
        TaskResult::Label(LabelResult {
            outcomes: vec![
                SceneOutcome::Labelled {
                    scene: scene(),
                    settle_steps: 61,
                    scenarios: vec![label(0), label(1)],
                },
                SceneOutcome::Rejected {
                    id: SceneId(13),
                    key: key(SceneKind::Tower),
                    reason: RejectReason::NotSettled {
                        max_speed_mps: 0.01,
                        max_spin_radps: 0.2,
                    },
                },
                SceneOutcome::Rejected {
                    id: SceneId(14),
                    key: key(SceneKind::Jenga),
                    reason: RejectReason::Drifted { max_drift_m: 0.006 },
                },
                SceneOutcome::Rejected {
                    id: SceneId(15),
                    key: key(SceneKind::Clutter),
                    reason: RejectReason::NoBlocks,
                },
                SceneOutcome::Rejected {
                    id: SceneId(16),
                    key: key(SceneKind::Explicit),
                    reason: RejectReason::PhysicsBlowUp,
                },
            ],
        }),
        TaskResult::Shard(ShardResult {
            bytes: 1 << 40,
            sha256: "ab".repeat(32),
            scenarios: 64,
            positives: 30,
        }),
    ];
    for r in results {
        let req = rpc::CompleteRequest {
            result: Some(result_to_pb(&r)),
            ..rpc::CompleteRequest::default()
        };
        let back = through_bytes(&req);
        assert_eq!(result_from_pb(back.result.as_ref()).unwrap(), r);
    }
}

#[test]
fn malformed_messages_are_refused_with_the_field_named() {
    let err = |t: rpc::lease::Task| task_from_pb(Some(&t)).unwrap_err().to_string();
    let rpc::lease::Task::Label(good) = task_to_pb(&TaskDoc::Label {
        generation: generation(),
        first: 0,
        count: 1,
    }) else {
        unreachable!("a label task");
    };
    let with_json = |edit: &dyn Fn(&mut serde_json::Value)| {
        let mut t = good.clone();
        if let Some(g) = t.generation.as_mut() {
            let mut v: serde_json::Value = serde_json::from_str(&g.json).unwrap();
            edit(&mut v);
            g.json = v.to_string();
        }
        err(rpc::lease::Task::Label(t))
    };
    let e = with_json(&|v| {
        v.as_object_mut().unwrap().remove("label");
    });
    assert!(e.contains("generation.json") && e.contains("label"), "{e}");
    let e = with_json(&|v| {
        v["label"]["extraction"]["frictions"]
            .as_array_mut()
            .unwrap()
            .pop();
    });
    assert!(
        e.contains("generation.json") && e.contains("label.extraction.frictions"),
        "{e}"
    );
    let e = with_json(&|v| v["physics"]["dt_s"] = serde_json::Value::Null);
    assert!(e.contains("physics.dt_s"), "{e}");
    let e = with_json(&|v| v["physics"]["dt_s"] = serde_json::json!(-1.0));
    assert!(e.contains("physics.dt_s"), "{e}");
    let mut newer = good.clone();
    if let Some(g) = newer.generation.as_mut() {
        g.generator_version = "99".into();
    }
    let e = err(rpc::lease::Task::Label(newer));
    assert!(
        e.contains("generation.generator_version") && e.contains("\"99\""),
        "{e}"
    );
    let mut huge = good.clone();
    if let Some(g) = huge.generation.as_mut() {
        g.json = " ".repeat(settings::MAX_SETTINGS_JSON_BYTES + 1);
    }
    assert!(err(rpc::lease::Task::Label(huge)).contains("more than the"));
    assert!(task_from_pb(None)
        .unwrap_err()
        .to_string()
        .contains("task: missing"));

    let rpc::complete_request::Result::Label(mut r) =
        result_to_pb(&TaskResult::Label(LabelResult {
            outcomes: vec![SceneOutcome::Labelled {
                scene: scene(),
                settle_steps: 1,
                scenarios: vec![label(0)],
            }],
        }))
    else {
        unreachable!("a label result");
    };
    if let Some(rpc::scene_outcome::Outcome::Labelled(l)) = r.outcomes[0].outcome.as_mut() {
        l.scenarios[0].directions[0].direction = 99;
        l.scene.as_mut().unwrap().blocks[1].size.pop();
    }
    let e = result_from_pb(Some(&rpc::complete_request::Result::Label(r.clone())))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("result.outcomes[0].scenarios[0].directions[0].direction"),
        "{e}"
    );
    if let Some(rpc::scene_outcome::Outcome::Labelled(l)) = r.outcomes[0].outcome.as_mut() {
        l.scenarios[0].directions.clear();
        l.scenarios[0].outcome_checks.clear();
    }
    let e = result_from_pb(Some(&rpc::complete_request::Result::Label(r)))
        .unwrap_err()
        .to_string();
    assert!(e.contains("result.outcomes[0].scene.blocks[1].size"), "{e}");
    assert!(result_from_pb(None)
        .unwrap_err()
        .to_string()
        .contains("result: missing"));
}

/// Every number of `v` replaced by a distinct one (integers stay integers), so a field carried
/// into another's place cannot go unnoticed.
fn distinct_numbers(v: &mut serde_json::Value, next: &mut u64) {
    match v {
        serde_json::Value::Number(n) => {
            *next += 1;
            *v = if n.is_f64() {
                serde_json::json!(*next as f64 + 0.25)
            } else {
                serde_json::json!(*next)
            };
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(|x| distinct_numbers(x, next)),
        serde_json::Value::Object(o) => o.values_mut().for_each(|x| distinct_numbers(x, next)),
        _ => {}
    }
}

#[test]
fn every_setting_keeps_its_own_value_on_the_wire() {
    let mut g = generation();
    g.skill_scenes_per_param = Some(5);
    g.label.extraction.friction_skew = 0.05;
    let mut json = serde_json::to_value(&g).unwrap();
    let mut next = 0;
    distinct_numbers(&mut json, &mut next);
    assert!(next > 40, "every setting counted: {next}");
    let g: GenSpec = serde_json::from_value(json).unwrap();
    let back = settings::decode_generation(&through_bytes(&generation_to_pb(&g))).unwrap();
    assert_eq!(back, g);

    let mut render = serde_json::to_value(RenderConfig::default()).unwrap();
    let mut next = 0;
    distinct_numbers(&mut render, &mut next);
    let render: RenderConfig = serde_json::from_value(render).unwrap();
    let wire = through_bytes(&render_to_pb(&render));
    let back: RenderConfig = serde_json::from_str(&wire.json).unwrap();
    assert_eq!(back, render);
}
