//! Resolved generation and render settings on the wire, each in its stored JSON form: a
//! generation spec is read back through the one [`StoredGeneration::upgrade`] and the one
//! validation, so a setting is defined once, in its settings struct (and, when its absence
//! meant something, in `versions.rs`), and no field is copied here by hand. Why not a message
//! per settings struct: every generator version added fields, and each was then written in five
//! places; the stored form is what the coordinator's job rows and a manifest already keep (as
//! Quickwit sends its index config).

use farm_plan::render_config::RenderConfig;
use farm_plan::spec::GenSpec;
use farm_plan::versions::{GeneratorVersion, StoredGeneration};
use farm_schemas::pb::rpc;

use super::bad;
use crate::error::Result;

/// Most bytes a settings document may have on the wire: a resolved spec is a few KB (its
/// parameter lists are bounded by `job_spec::MAX_PARAMS`).
pub const MAX_SETTINGS_JSON_BYTES: usize = 64 << 10;

/// JSON of settings that serialise without fail (plain structs with string keys; a non-finite
/// `f64` becomes `null`, which the decoding side refuses naming the field).
fn json<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_string(v).unwrap_or_default()
}

fn parse(field: &str, text: &str) -> Result<serde_json::Value> {
    if text.len() > MAX_SETTINGS_JSON_BYTES {
        return Err(bad(
            field,
            format!(
                "{} bytes, more than the {MAX_SETTINGS_JSON_BYTES} a settings document may have",
                text.len()
            ),
        ));
    }
    serde_json::from_str(text).map_err(|e| bad(field, format!("not JSON: {e}")))
}

/// A resolved generation spec as it goes on the wire: its JSON, at the version this build
/// writes.
pub fn generation_to_pb(g: &GenSpec) -> rpc::GenerationSpec {
    rpc::GenerationSpec {
        generator_version: GeneratorVersion::CURRENT.as_str().into(),
        json: json(g),
    }
}

/// A generation spec from the wire: upgraded from the version it names, then validated as any
/// spec is.
pub fn generation_from_pb(g: &rpc::GenerationSpec) -> Result<GenSpec> {
    let spec = decode_generation(g)?;
    spec.validate()
        .map_err(|e| bad("generation", e.to_string()))?;
    Ok(spec)
}

/// The spec a message holds, upgraded, before validation.
pub(super) fn decode_generation(g: &rpc::GenerationSpec) -> Result<GenSpec> {
    let version = GeneratorVersion::parse(&g.generator_version)
        .map_err(|e| bad("generation.generator_version", e.to_string()))?;
    let json = parse("generation.json", &g.json)?;
    StoredGeneration { version, json }
        .upgrade()
        .map_err(|e| bad("generation.json", e.to_string()))
}

/// Renderer settings as they go on the wire.
pub fn render_to_pb(r: &RenderConfig) -> rpc::RenderConfig {
    rpc::RenderConfig { json: json(r) }
}

/// Renderer settings from the wire, validated.
pub fn render_from_pb(r: &rpc::RenderConfig) -> Result<RenderConfig> {
    let json = parse("render.json", &r.json)?;
    let cfg: RenderConfig = serde_path_to_error::deserialize(json)
        .map_err(|e| bad(&format!("render.{}", e.path()), e.inner().to_string()))?;
    cfg.validate().map_err(|e| bad("render", e.to_string()))?;
    Ok(cfg)
}
