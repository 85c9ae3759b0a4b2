//! Resolved generation and render settings on the wire.

use farm_plan::config::{EnsembleConfig, LabelConfig, PhysicsConfig, SkillMode, SpeedConfig};
use farm_plan::render_config::{Backend, RenderConfig};
use farm_plan::spec::{GenSpec, KindSpec, NoiseConfig};
use farm_schemas::convert::{array, model_from_pb, model_to_pb};
use farm_schemas::pb::{farm as data, rpc};

use super::{bad, need, schema, SOURCE};
use crate::error::Result;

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
        prediction_distance_m: p.prediction_distance_m,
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
        prediction_distance_m: p.prediction_distance_m,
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
        ensemble: (!l.ensemble.is_off()).then_some(rpc::EnsembleConfig {
            rollouts: l.ensemble.rollouts,
            extent_tolerance_m: l.ensemble.extent_tolerance_m,
            friction_spread: l.ensemble.friction_spread,
            pose_offset_m: l.ensemble.pose_offset_m,
        }),
        speed: Some(rpc::SpeedConfig {
            rest_stop: l.speed.rest_stop,
            freeze_unreached: l.speed.freeze_unreached,
            stop_when_decided: l.speed.stop_when_decided,
        }),
        cross_check_rule: l.cross_check_rule,
        cross_check_meshes: l.cross_check_meshes,
        deletion_step_s: l.deletion_step_s,
        deletion_rest_scale: l.deletion_rest_scale,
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
        ensemble: l
            .ensemble
            .as_ref()
            .map_or_else(EnsembleConfig::default, |e| EnsembleConfig {
                rollouts: e.rollouts,
                extent_tolerance_m: e.extent_tolerance_m,
                friction_spread: e.friction_spread,
                pose_offset_m: e.pose_offset_m,
            }),
        speed: l
            .speed
            .as_ref()
            .map(|s| SpeedConfig {
                rest_stop: s.rest_stop,
                freeze_unreached: s.freeze_unreached,
                stop_when_decided: s.stop_when_decided,
            })
            .ok_or_else(|| bad("generation.label.speed", "missing"))?,
        cross_check_rule: l.cross_check_rule,
        cross_check_meshes: l.cross_check_meshes,
        deletion_step_s: l.deletion_step_s,
        deletion_rest_scale: l.deletion_rest_scale,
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
