//! The task documents and results on the wire: the farm's own types (`farm_plan::task_doc`,
//! the resolved generation and render settings, scenes and labels) to their protobuf messages
//! and back. Every field is carried exactly (an `f64` as a `double`, an unset option as an
//! unset field), so a shard written from a decoded task is the shard its plan fixed; decoding
//! checks every enum, array length and required message and names the field at fault.

use farm_dataset::Location;
use farm_plan::config::{LabelConfig, PhysicsConfig, SkillMode};
use farm_plan::render_config::{Backend, RenderConfig};
use farm_plan::shard_plan::{ShardScene, ShardTask};
use farm_plan::spec::{GenSpec, KindSpec, NoiseConfig};
use farm_plan::split::Split;
use farm_plan::task_doc::{LabelResult, ShardResult, TaskDoc, TaskResult};
use farm_plan::SceneOutcome;
use farm_schemas::convert::{
    array, direction_from_pb, direction_to_pb, friction_from_pb, friction_to_pb, kind_from_pb,
    kind_to_pb, model_from_pb, model_to_pb,
};
use farm_schemas::pb::{farm as data, rpc};
use farm_schemas::{
    AgnosticLabel, Block, CrossCheck, CrossCheckOutcome, DirectionLabel, ExtractionOutcome,
    RejectReason, ScenarioLabel, Scene, SceneId, SceneKey, SkillLabels,
};

use crate::error::{Result, RpcError};

/// What errors name as the message's source.
const SOURCE: &str = "message";

fn bad(field: &str, message: impl Into<String>) -> RpcError {
    RpcError::Protocol(format!("{field}: {}", message.into()))
}

fn schema(e: farm_schemas::SchemaError) -> RpcError {
    RpcError::Protocol(e.to_string())
}

fn need<'a, T>(v: &'a Option<T>, field: &str) -> Result<&'a T> {
    v.as_ref().ok_or_else(|| bad(field, "missing"))
}

// ---- generation and render settings ----

fn kind_spec_to_pb(k: &KindSpec) -> rpc::KindSpec {
    rpc::KindSpec {
        params: k.params.clone(),
        scenes_per_param: k.scenes_per_param,
    }
}

fn kind_spec_from_pb(k: &rpc::KindSpec) -> KindSpec {
    KindSpec {
        params: k.params.clone(),
        scenes_per_param: k.scenes_per_param,
    }
}

fn physics_to_pb(p: &PhysicsConfig) -> rpc::PhysicsConfig {
    rpc::PhysicsConfig {
        dt_s: p.dt_s,
        solver_iterations: u32::try_from(p.solver_iterations).unwrap_or(u32::MAX),
        contact_hz: p.contact_hz,
        static_contact_hz: p.static_contact_hz,
        contact_damping: p.contact_damping,
        gravity_mps2: p.gravity_mps2,
        table_half_extent_m: p.table_half_extent_m,
        default_friction: p.default_friction,
        restitution: p.restitution,
        settle_speed_mps: p.settle_speed_mps,
        settle_spin_radps: p.settle_spin_radps,
        settle_window_s: p.settle_window_s,
        settle_min_s: p.settle_min_s,
        settle_max_s: p.settle_max_s,
        settle_max_drift_m: p.settle_max_drift_m,
        blow_up_speed_mps: p.blow_up_speed_mps,
        contact_recycling: p.contact_recycling,
    }
}

fn physics_from_pb(p: &rpc::PhysicsConfig) -> PhysicsConfig {
    PhysicsConfig {
        dt_s: p.dt_s,
        solver_iterations: p.solver_iterations as usize,
        contact_hz: p.contact_hz,
        static_contact_hz: p.static_contact_hz,
        contact_damping: p.contact_damping,
        gravity_mps2: p.gravity_mps2,
        table_half_extent_m: p.table_half_extent_m,
        default_friction: p.default_friction,
        restitution: p.restitution,
        settle_speed_mps: p.settle_speed_mps,
        settle_spin_radps: p.settle_spin_radps,
        settle_window_s: p.settle_window_s,
        settle_min_s: p.settle_min_s,
        settle_max_s: p.settle_max_s,
        settle_max_drift_m: p.settle_max_drift_m,
        blow_up_speed_mps: p.blow_up_speed_mps,
        contact_recycling: p.contact_recycling,
    }
}

fn skill_mode_to_pb(m: SkillMode) -> rpc::SkillMode {
    match m {
        SkillMode::Off => rpc::SkillMode::Off,
        SkillMode::All => rpc::SkillMode::All,
        SkillMode::AgnosticStable => rpc::SkillMode::AgnosticStable,
    }
}

fn skill_mode_from_pb(v: i32) -> Result<SkillMode> {
    match rpc::SkillMode::try_from(v) {
        Ok(rpc::SkillMode::Off) => Ok(SkillMode::Off),
        Ok(rpc::SkillMode::All) => Ok(SkillMode::All),
        Ok(rpc::SkillMode::AgnosticStable) => Ok(SkillMode::AgnosticStable),
        _ => Err(bad(
            "generation.label.skill_mode",
            format!("unknown value {v}"),
        )),
    }
}

fn label_to_pb(l: &LabelConfig) -> rpc::LabelConfig {
    rpc::LabelConfig {
        agnostic_duration_s: l.agnostic_duration_s,
        displacement_threshold_m: l.displacement_threshold_m,
        velocity_threshold_mps: l.velocity_threshold_mps,
        extraction_distance_m: l.extraction_distance_m,
        extraction_accel_mps2: l.extraction_accel_mps2,
        extraction_threshold_m: l.extraction_threshold_m,
        frictions: l.frictions.to_vec(),
        skill_mode: skill_mode_to_pb(l.skill_mode) as i32,
        extraction: model_to_pb(l.extraction) as i32,
        borderline_ratio: l.borderline_ratio,
        cross_check_scenes_per_param: l.cross_check_scenes_per_param,
        friction_skew: l.friction_skew,
        load_share_margin: l.load_share_margin,
    }
}

fn label_from_pb(l: &rpc::LabelConfig) -> Result<LabelConfig> {
    if l.extraction == data::ExtractionModel::Unspecified as i32 {
        return Err(bad("generation.label.extraction", "missing"));
    }
    Ok(LabelConfig {
        agnostic_duration_s: l.agnostic_duration_s,
        displacement_threshold_m: l.displacement_threshold_m,
        velocity_threshold_mps: l.velocity_threshold_mps,
        extraction_distance_m: l.extraction_distance_m,
        extraction_accel_mps2: l.extraction_accel_mps2,
        extraction_threshold_m: l.extraction_threshold_m,
        frictions: array(SOURCE, "generation.label.frictions", &l.frictions).map_err(schema)?,
        skill_mode: skill_mode_from_pb(l.skill_mode)?,
        extraction: model_from_pb(SOURCE, "generation.label.extraction", l.extraction)
            .map_err(schema)?,
        borderline_ratio: l.borderline_ratio,
        cross_check_scenes_per_param: l.cross_check_scenes_per_param,
        friction_skew: l.friction_skew,
        load_share_margin: l.load_share_margin,
    })
}

/// A resolved generation spec as it goes on the wire.
pub fn generation_to_pb(g: &GenSpec) -> rpc::GenerationSpec {
    rpc::GenerationSpec {
        seed: g.seed,
        tower: Some(kind_spec_to_pb(&g.tower)),
        clutter: Some(kind_spec_to_pb(&g.clutter)),
        jenga: Some(kind_spec_to_pb(&g.jenga)),
        noise: Some(rpc::NoiseConfig {
            jenga_position_jitter_m: g.noise.jenga_position_jitter_m,
            clutter_size_jitter: g.noise.clutter_size_jitter,
        }),
        skill_scenes_per_param: g.skill_scenes_per_param,
        physics: Some(physics_to_pb(&g.physics)),
        label: Some(label_to_pb(&g.label)),
    }
}

/// A generation spec from the wire, validated as any spec is.
pub fn generation_from_pb(g: &rpc::GenerationSpec) -> Result<GenSpec> {
    let noise = need(&g.noise, "generation.noise")?;
    let spec = GenSpec {
        seed: g.seed,
        tower: kind_spec_from_pb(need(&g.tower, "generation.tower")?),
        clutter: kind_spec_from_pb(need(&g.clutter, "generation.clutter")?),
        jenga: kind_spec_from_pb(need(&g.jenga, "generation.jenga")?),
        noise: NoiseConfig {
            jenga_position_jitter_m: noise.jenga_position_jitter_m,
            clutter_size_jitter: noise.clutter_size_jitter,
        },
        skill_scenes_per_param: g.skill_scenes_per_param,
        physics: physics_from_pb(need(&g.physics, "generation.physics")?),
        label: label_from_pb(need(&g.label, "generation.label")?)?,
    };
    spec.validate()
        .map_err(|e| bad("generation", e.to_string()))?;
    Ok(spec)
}

fn backend_to_pb(b: Backend) -> rpc::Backend {
    match b {
        Backend::Osmesa => rpc::Backend::Osmesa,
        Backend::Egl => rpc::Backend::Egl,
    }
}

/// Renderer settings as they go on the wire.
pub fn render_to_pb(r: &RenderConfig) -> rpc::RenderConfig {
    rpc::RenderConfig {
        backend: backend_to_pb(r.backend) as i32,
        width: r.width,
        height: r.height,
        views: r.views,
        radius_m: r.radius_m,
        elevation_deg: r.elevation_deg,
        azimuth_span_deg: r.azimuth_span_deg,
        fovy_deg: r.fovy_deg,
        shadow_size: r.shadow_size,
        shadows: r.shadows,
        msaa_samples: r.msaa_samples,
        camera_jitter_m: r.camera_jitter_m,
        depth_noise_m: r.depth_noise_m,
    }
}

/// Renderer settings from the wire, validated.
pub fn render_from_pb(r: &rpc::RenderConfig) -> Result<RenderConfig> {
    let backend = match rpc::Backend::try_from(r.backend) {
        Ok(rpc::Backend::Osmesa) => Backend::Osmesa,
        Ok(rpc::Backend::Egl) => Backend::Egl,
        _ => {
            return Err(bad(
                "render.backend",
                format!("unknown value {}", r.backend),
            ))
        }
    };
    let cfg = RenderConfig {
        backend,
        width: r.width,
        height: r.height,
        views: r.views,
        radius_m: r.radius_m,
        elevation_deg: r.elevation_deg,
        azimuth_span_deg: r.azimuth_span_deg,
        fovy_deg: r.fovy_deg,
        shadow_size: r.shadow_size,
        shadows: r.shadows,
        msaa_samples: r.msaa_samples,
        camera_jitter_m: r.camera_jitter_m,
        depth_noise_m: r.depth_noise_m,
    };
    cfg.validate().map_err(|e| bad("render", e.to_string()))?;
    Ok(cfg)
}

// ---- scenes and labels ----

fn key_to_pb(k: SceneKey) -> data::SceneKey {
    data::SceneKey {
        kind: kind_to_pb(k.kind) as i32,
        param: k.param,
        ordinal: k.ordinal,
    }
}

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

fn label_record_to_pb(l: &ScenarioLabel) -> rpc::ScenarioLabel {
    let a = &l.agnostic;
    rpc::ScenarioLabel {
        scene: l.scene.0,
        key: Some(key_to_pb(l.key)),
        name: l.name.clone(),
        target: l.target,
        num_blocks: l.num_blocks,
        agnostic: Some(data::AgnosticLabel {
            stable: a.stable,
            max_corner_displacement_m: a.max_corner_displacement_m,
            peak_dv_mps: a.peak_dv_mps,
            effect: a.effect.clone(),
            borderline: a.borderline,
        }),
        skill: l.skill.as_ref().map(|s| rpc::SkillLabels {
            directions: s
                .directions
                .iter()
                .map(|d| rpc::DirectionLabel {
                    direction: direction_to_pb(d.direction) as i32,
                    outcomes: d
                        .outcomes
                        .iter()
                        .map(|o| rpc::ExtractionOutcome {
                            friction: friction_to_pb(o.friction) as i32,
                            mu: o.mu,
                            safe: o.safe,
                            max_displacement_m: o.max_displacement_m,
                            effect: o.effect.clone(),
                            borderline: o.borderline,
                            skewed_displacement_m: skewed_to_pb(o.skewed_displacement_m),
                            load_share: o.load_share,
                        })
                        .collect(),
                    continuous: d.continuous,
                })
                .collect(),
        }),
        extraction: model_to_pb(l.extraction) as i32,
        cross_check: l.cross_check.as_ref().map(|c| rpc::CrossCheck {
            engine: c.engine.clone(),
            agnostic_stable: c.agnostic_stable,
            agnostic_max_displacement_m: c.agnostic_max_displacement_m,
            agnostic_agrees: c.agnostic_agrees,
            directions: c
                .directions
                .iter()
                .map(|o| rpc::CrossCheckOutcome {
                    direction: direction_to_pb(o.direction) as i32,
                    friction: friction_to_pb(o.friction) as i32,
                    safe: o.safe,
                    max_displacement_m: o.max_displacement_m,
                    agrees: o.agrees,
                    skewed_displacement_m: skewed_to_pb(o.skewed_displacement_m),
                    load_share: o.load_share,
                })
                .collect(),
        }),
    }
}

fn extraction_from_pb(o: &rpc::ExtractionOutcome, field: &str) -> Result<ExtractionOutcome> {
    Ok(ExtractionOutcome {
        friction: friction_from_pb(SOURCE, &format!("{field}.friction"), o.friction)
            .map_err(schema)?,
        mu: o.mu,
        safe: o.safe,
        max_displacement_m: o.max_displacement_m,
        effect: o.effect.clone(),
        borderline: o.borderline,
        skewed_displacement_m: skewed_from_pb(
            &o.skewed_displacement_m,
            &format!("{field}.skewed_displacement_m"),
        )?,
        load_share: o.load_share,
    })
}

fn label_record_from_pb(l: &rpc::ScenarioLabel, field: &str) -> Result<ScenarioLabel> {
    let a = need(&l.agnostic, &format!("{field}.agnostic"))?;
    let skill = match &l.skill {
        None => None,
        Some(s) => {
            let mut directions = Vec::with_capacity(s.directions.len());
            for (i, d) in s.directions.iter().enumerate() {
                let df = format!("{field}.skill.directions[{i}]");
                let mut outcomes = Vec::with_capacity(d.outcomes.len());
                for (j, o) in d.outcomes.iter().enumerate() {
                    outcomes.push(extraction_from_pb(o, &format!("{df}.outcomes[{j}]"))?);
                }
                directions.push(DirectionLabel {
                    direction: direction_from_pb(SOURCE, &format!("{df}.direction"), d.direction)
                        .map_err(schema)?,
                    outcomes,
                    continuous: d.continuous,
                });
            }
            Some(SkillLabels { directions })
        }
    };
    let cross_check = match &l.cross_check {
        None => None,
        Some(c) => {
            let mut directions = Vec::with_capacity(c.directions.len());
            for (i, o) in c.directions.iter().enumerate() {
                let of = format!("{field}.cross_check.directions[{i}]");
                directions.push(CrossCheckOutcome {
                    direction: direction_from_pb(SOURCE, &format!("{of}.direction"), o.direction)
                        .map_err(schema)?,
                    friction: friction_from_pb(SOURCE, &format!("{of}.friction"), o.friction)
                        .map_err(schema)?,
                    safe: o.safe,
                    max_displacement_m: o.max_displacement_m,
                    agrees: o.agrees,
                    skewed_displacement_m: skewed_from_pb(
                        &o.skewed_displacement_m,
                        &format!("{of}.skewed_displacement_m"),
                    )?,
                    load_share: o.load_share,
                });
            }
            Some(CrossCheck {
                engine: c.engine.clone(),
                agnostic_stable: c.agnostic_stable,
                agnostic_max_displacement_m: c.agnostic_max_displacement_m,
                agnostic_agrees: c.agnostic_agrees,
                directions,
            })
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
        agnostic: AgnosticLabel {
            stable: a.stable,
            max_corner_displacement_m: a.max_corner_displacement_m,
            peak_dv_mps: a.peak_dv_mps,
            effect: a.effect.clone(),
            borderline: a.borderline,
        },
        skill,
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

fn outcome_to_pb(o: &SceneOutcome) -> rpc::SceneOutcome {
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

fn outcome_from_pb(o: &rpc::SceneOutcome, field: &str) -> Result<SceneOutcome> {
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

fn split_to_pb(s: Split) -> data::Split {
    farm_plan::shard_plan::pb_split(s)
}

fn split_from_pb(v: i32, field: &str) -> Result<Split> {
    match data::Split::try_from(v) {
        Ok(data::Split::Train) => Ok(Split::Train),
        Ok(data::Split::Val) => Ok(Split::Val),
        Ok(data::Split::Test) => Ok(Split::Test),
        _ => Err(bad(field, format!("unknown split {v}"))),
    }
}

fn shard_scene_to_pb(s: &ShardScene) -> rpc::ShardScene {
    rpc::ShardScene {
        scene: Some(scene_to_pb(&s.scene)),
        labels: s.labels.iter().map(label_record_to_pb).collect(),
    }
}

fn shard_scene_from_pb(s: &rpc::ShardScene, field: &str) -> Result<ShardScene> {
    let mut labels = Vec::with_capacity(s.labels.len());
    for (i, l) in s.labels.iter().enumerate() {
        labels.push(label_record_from_pb(l, &format!("{field}.labels[{i}]"))?);
    }
    Ok(ShardScene {
        scene: scene_from_pb(&s.scene, &format!("{field}.scene"))?,
        labels,
    })
}

// ---- task documents and results ----

/// A leased task's document as it goes on the wire.
pub fn task_to_pb(doc: &TaskDoc) -> rpc::lease::Task {
    match doc {
        TaskDoc::Label {
            generation,
            first,
            count,
        } => rpc::lease::Task::Label(rpc::LabelTask {
            generation: Some(generation_to_pb(generation)),
            first: *first,
            count: *count,
        }),
        TaskDoc::Shard {
            generation,
            render,
            tmp,
            task,
        } => rpc::lease::Task::Shard(rpc::ShardTask {
            generation: Some(generation_to_pb(generation)),
            render: Some(render_to_pb(render)),
            tmp: tmp.to_string(),
            plan: Some(rpc::ShardPlan {
                split: split_to_pb(task.split) as i32,
                index: task.index,
                path: task.path.clone(),
                scenes: task.scenes.iter().map(shard_scene_to_pb).collect(),
            }),
        }),
    }
}

/// A leased task's document from the wire; `None` (a lease without one) is an error.
pub fn task_from_pb(task: Option<&rpc::lease::Task>) -> Result<TaskDoc> {
    match task {
        Some(rpc::lease::Task::Label(t)) => Ok(TaskDoc::Label {
            generation: generation_from_pb(need(&t.generation, "task.generation")?)?,
            first: t.first,
            count: t.count,
        }),
        Some(rpc::lease::Task::Shard(t)) => {
            let plan = need(&t.plan, "task.plan")?;
            let mut scenes = Vec::with_capacity(plan.scenes.len());
            for (i, s) in plan.scenes.iter().enumerate() {
                scenes.push(shard_scene_from_pb(s, &format!("task.plan.scenes[{i}]"))?);
            }
            Ok(TaskDoc::Shard {
                generation: generation_from_pb(need(&t.generation, "task.generation")?)?,
                render: render_from_pb(need(&t.render, "task.render")?)?,
                tmp: Location::parse(&t.tmp).map_err(|e| bad("task.tmp", e.to_string()))?,
                task: ShardTask {
                    split: split_from_pb(plan.split, "task.plan.split")?,
                    index: plan.index,
                    path: plan.path.clone(),
                    scenes,
                },
            })
        }
        None => Err(bad("task", "missing")),
    }
}

/// A task's result as it goes on the wire.
pub fn result_to_pb(result: &TaskResult) -> rpc::complete_request::Result {
    match result {
        TaskResult::Label(r) => rpc::complete_request::Result::Label(rpc::LabelResult {
            outcomes: r.outcomes.iter().map(outcome_to_pb).collect(),
        }),
        TaskResult::Shard(r) => rpc::complete_request::Result::Shard(rpc::ShardResult {
            bytes: r.bytes,
            sha256: r.sha256.clone(),
            scenarios: r.scenarios,
            positives: r.positives,
        }),
    }
}

/// A task's result from the wire; `None` (a completion without one) is an error.
pub fn result_from_pb(result: Option<&rpc::complete_request::Result>) -> Result<TaskResult> {
    match result {
        Some(rpc::complete_request::Result::Label(r)) => {
            let mut outcomes = Vec::with_capacity(r.outcomes.len());
            for (i, o) in r.outcomes.iter().enumerate() {
                outcomes.push(outcome_from_pb(o, &format!("result.outcomes[{i}]"))?);
            }
            Ok(TaskResult::Label(LabelResult { outcomes }))
        }
        Some(rpc::complete_request::Result::Shard(r)) => Ok(TaskResult::Shard(ShardResult {
            bytes: r.bytes,
            sha256: r.sha256.clone(),
            scenarios: r.scenarios,
            positives: r.positives,
        })),
        None => Err(bad("result", "missing")),
    }
}

#[cfg(test)]
mod tests;
