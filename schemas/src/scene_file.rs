//! Explicit scenes read from a JSON file (format in README.md, "Scene files").
//!
//! Parsing reports the JSON path of the offending value (`scenes[0].blocks[2].size[1]`) and what
//! was expected; geometric checks that need collision queries (interpenetration) live with the
//! physics in the worker.

use serde::{Deserialize, Serialize};

use crate::error::{Result, SchemaError};
use crate::ids::SceneKind;
use crate::scene::Block;

/// Largest accepted deviation of a quaternion's norm from 1.
const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;

/// Largest accepted block extent (m): anything larger is a unit mistake (mm for m).
const MAX_BLOCK_EXTENT_M: f64 = 2.0;

/// A scene file: a list of scenes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    /// The scenes, labelled in order.
    pub scenes: Vec<FileScene>,
}

/// One scene in a scene file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FileScene {
    /// Optional name, carried into the labels.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// What kind of arrangement this is (`tower`, `clutter`, `jenga`; default `explicit`), so
    /// reconstructed real scenes are reported beside generated ones of their kind.
    #[serde(default, rename = "type", skip_serializing_if = "Option::is_none")]
    pub kind: Option<SceneKind>,
    /// The blocks.
    pub blocks: Vec<Block>,
}

/// Parses and validates scene-file text. `path` is only used in error messages.
pub fn parse_scene_file(path: &str, text: &str) -> Result<SceneFile> {
    let de = &mut serde_json::Deserializer::from_str(text);
    let file: SceneFile = serde_path_to_error::deserialize(de).map_err(|e| {
        let field = e.path().to_string();
        let inner = e.into_inner();
        SchemaError::Parse {
            path: path.to_string(),
            field: if field == "." {
                "(top level)".to_string()
            } else {
                field
            },
            message: inner.to_string(),
        }
    })?;
    validate(path, &file)?;
    Ok(file)
}

fn invalid(path: &str, field: String, message: String) -> SchemaError {
    SchemaError::Invalid {
        path: path.to_string(),
        field,
        message,
    }
}

fn validate(path: &str, file: &SceneFile) -> Result<()> {
    if file.scenes.is_empty() {
        return Err(invalid(
            path,
            "scenes".into(),
            "expected at least one scene".into(),
        ));
    }
    for (s, scene) in file.scenes.iter().enumerate() {
        if scene.blocks.is_empty() {
            return Err(invalid(
                path,
                format!("scenes[{s}].blocks"),
                "expected at least one block".into(),
            ));
        }
        for (b, block) in scene.blocks.iter().enumerate() {
            validate_block(path, &format!("scenes[{s}].blocks[{b}]"), block)?;
        }
    }
    Ok(())
}

/// Checks one block's numbers; `field` is its JSON path.
pub fn validate_block(path: &str, field: &str, block: &Block) -> Result<()> {
    for (i, v) in block.size.iter().enumerate() {
        if !v.is_finite() || *v <= 0.0 || *v > MAX_BLOCK_EXTENT_M {
            return Err(invalid(
                path,
                format!("{field}.size[{i}]"),
                format!("expected a full extent in metres in (0, {MAX_BLOCK_EXTENT_M}], got {v}"),
            ));
        }
    }
    for (i, v) in block.position.iter().enumerate() {
        if !v.is_finite() {
            return Err(invalid(
                path,
                format!("{field}.position[{i}]"),
                format!("expected a finite coordinate in metres, got {v}"),
            ));
        }
    }
    for (i, v) in block.quaternion.iter().enumerate() {
        if !v.is_finite() {
            return Err(invalid(
                path,
                format!("{field}.quaternion[{i}]"),
                format!("expected a finite quaternion component, got {v}"),
            ));
        }
    }
    let norm = block.quaternion.iter().map(|v| v * v).sum::<f64>().sqrt();
    if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
        return Err(invalid(
            path,
            format!("{field}.quaternion"),
            format!("expected a unit quaternion (w, x, y, z), got norm {norm}"),
        ));
    }
    if let Some(m) = block.mass {
        if !m.is_finite() || m <= 0.0 {
            return Err(invalid(
                path,
                format!("{field}.mass"),
                format!("expected a positive mass in kg, got {m}"),
            ));
        }
    }
    if let Some(f) = block.friction {
        if !f.is_finite() || !(0.0..=10.0).contains(&f) {
            return Err(invalid(
                path,
                format!("{field}.friction"),
                format!("expected a friction coefficient in [0, 10], got {f}"),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"{"scenes":[{"name":"a","blocks":[
        {"size":[0.075,0.025,0.015],"position":[0,0,0.0075],"quaternion":[1,0,0,0]}]}]}"#;

    #[test]
    fn parses_a_good_file() {
        let f = parse_scene_file("x.json", GOOD).unwrap();
        assert_eq!(f.scenes[0].blocks.len(), 1);
        assert_eq!(f.scenes[0].name.as_deref(), Some("a"));
    }

    #[test]
    fn names_the_field_of_a_type_error() {
        let text = GOOD.replace("[0.075,0.025,0.015]", "[0.075,\"x\",0.015]");
        let e = parse_scene_file("x.json", &text).unwrap_err().to_string();
        assert!(e.contains("scenes[0].blocks[0].size[1]"), "{e}");
    }

    #[test]
    fn rejects_zero_and_negative_sizes() {
        for bad in ["0", "-0.01"] {
            let text = GOOD.replace("0.025,0.015", &format!("{bad},0.015"));
            let e = parse_scene_file("x.json", &text).unwrap_err().to_string();
            assert!(e.contains("scenes[0].blocks[0].size[1]"), "{e}");
        }
    }

    #[test]
    fn rejects_non_unit_quaternion_and_unknown_fields() {
        let text = GOOD.replace("[1,0,0,0]", "[2,0,0,0]");
        let e = parse_scene_file("x.json", &text).unwrap_err().to_string();
        assert!(e.contains("quaternion") && e.contains("unit"), "{e}");
        let text = GOOD.replace("\"size\"", "\"colour\":1,\"size\"");
        let e = parse_scene_file("x.json", &text).unwrap_err().to_string();
        assert!(e.contains("colour"), "{e}");
    }

    #[test]
    fn names_an_unknown_scene_type() {
        let text = GOOD.replace("\"name\":\"a\"", "\"name\":\"a\",\"type\":\"pyramid\"");
        let e = parse_scene_file("x.json", &text).unwrap_err().to_string();
        assert!(e.contains("scenes[0].type") && e.contains("pyramid"), "{e}");
    }
}
