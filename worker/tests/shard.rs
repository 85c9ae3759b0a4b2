//! Shards round-trip field for field and bit for bit, are deterministic, and refuse damage.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::path::Path;

use farm_dataset::read_shard;
use farm_plan::render_config::RenderConfig;
use farm_plan::{Preset, SceneOutcome};
use farm_schemas::pb::farm::Split;
use farm_worker::label_source;
use farm_worker::render::Renderer;
use farm_worker::shard::ShardWriter;

/// What one scenario put in the shard: label, blocks, RGB, depth and segmentation per view.
type Written = (
    farm_schemas::ScenarioLabel,
    Vec<farm_schemas::Block>,
    Vec<Vec<u8>>,
    Vec<Vec<f32>>,
    Vec<Vec<u8>>,
);

/// Writes the first `n` smoke scenes' scenarios to `path`; returns what was written.
fn write(path: &Path, n: usize) -> Vec<Written> {
    let mut spec = Preset::Smoke.spec();
    spec.seed = 9;
    let renderer = Renderer::new(RenderConfig::default()).unwrap();
    let meta = BTreeMap::from([(
        "job_spec".to_string(),
        serde_json::to_string(&spec).unwrap(),
    )]);
    let mut w = ShardWriter::create(path, meta).unwrap();
    let mut written = Vec::new();
    for src in spec.scenes().iter().take(n) {
        let SceneOutcome::Labelled {
            scene, scenarios, ..
        } = label_source(&spec, src)
        else {
            continue;
        };
        let mut sr = renderer.scene(spec.seed, &scene).unwrap();
        for l in &scenarios {
            let images = sr.scenario(l.target);
            w.write(l, &scene, Split::Train, spec.seed, &sr.views, &images)
                .unwrap();
            written.push((
                l.clone(),
                scene.blocks.clone(),
                images.rgb.clone(),
                sr.views.iter().map(|v| v.depth.clone()).collect(),
                sr.views.iter().map(|v| v.segmentation.clone()).collect(),
            ));
        }
    }
    let info = w.finish().unwrap();
    assert_eq!(info.scenarios as usize, written.len());
    assert_eq!(info.bytes, std::fs::metadata(path).unwrap().len());
    written
}

#[test]
fn shards_round_trip_and_are_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.mcap");
    let written = write(&a, 3);
    assert!(written.len() >= 3);
    let read = read_shard(&a).unwrap();
    assert_eq!(read.len(), written.len());
    for (r, (label, blocks, rgb, depth, seg)) in read.iter().zip(&written) {
        let mut want = label.clone();
        want.num_blocks = blocks.len() as u32;
        assert_eq!(&r.label, &want);
        for (rb, wb) in r.blocks.iter().zip(blocks) {
            assert_eq!(rb.size, wb.size);
            assert_eq!(rb.position, wb.position);
            assert_eq!(rb.quaternion, wb.quaternion);
        }
        assert_eq!(r.message.split, Split::Train as i32);
        assert_eq!(r.views.len(), rgb.len());
        for (k, v) in r.views.iter().enumerate() {
            assert!(v.rgb == rgb[k], "rgb differs");
            assert!(v
                .depth
                .iter()
                .zip(&depth[k])
                .all(|(a, b)| a.to_bits() == b.to_bits()));
            assert!(v.segmentation == seg[k]);
        }
    }
    let b = dir.path().join("b.mcap");
    write(&b, 3);
    assert!(
        std::fs::read(&a).unwrap() == std::fs::read(&b).unwrap(),
        "same input must give the same bytes"
    );
}

#[test]
fn damaged_shards_are_refused_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("shard.mcap");
    write(&path, 2);
    let good = std::fs::read(&path).unwrap();

    let truncated = dir.path().join("truncated.mcap");
    std::fs::write(&truncated, &good[..good.len() * 2 / 3]).unwrap();
    let e = read_shard(&truncated)
        .map(|s| s.len())
        .expect_err("truncated shard accepted")
        .to_string();
    assert!(e.contains("truncated.mcap"), "{e}");

    let flipped = dir.path().join("flipped.mcap");
    let mut bad = good.clone();
    let i = bad.len() / 2;
    bad[i] ^= 0x40;
    std::fs::write(&flipped, &bad).unwrap();
    let e = read_shard(&flipped)
        .map(|s| s.len())
        .expect_err("corrupt shard accepted")
        .to_string();
    assert!(e.contains("flipped.mcap"), "{e}");
}

#[test]
fn python_mcap_tools_decode_a_shard() {
    let python = Path::new(env!("CARGO_MANIFEST_DIR")).join("../.cache/pyvenv/bin/python");
    assert!(
        python.exists(),
        "run `bash scripts/setup.sh` first: it creates {}",
        python.display()
    );
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("interop.mcap");
    let written = write(&path, 2);
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/python/read_shard.py");
    let o = std::process::Command::new(&python)
        .arg(&script)
        .arg(&path)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let scenarios = v["scenarios"].as_array().unwrap();
    assert_eq!(scenarios.len(), written.len());
    for (s, (label, blocks, rgb, _, _)) in scenarios.iter().zip(&written) {
        assert_eq!(s["scene_id"], label.scene.0);
        assert_eq!(s["target"], label.target);
        assert_eq!(s["stable"], label.agnostic.stable);
        assert_eq!(s["effect"], serde_json::json!(label.agnostic.effect));
        assert_eq!(
            s["max_corner_displacement_m"].as_f64().unwrap(),
            label.agnostic.max_corner_displacement_m
        );
        assert_eq!(s["blocks"], blocks.len());
        assert_eq!(s["cameras"], rgb.len());
        assert_eq!(s["split"], Split::Train as i32);
    }
    let schemas: Vec<&str> = v["schemas"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_str().unwrap())
        .collect();
    assert_eq!(
        schemas,
        [
            "farm.v1.Scenario",
            "foxglove.RawImage",
            "foxglove.SceneUpdate"
        ]
    );
    let rgb0 = &v["images"]["/cam0/rgb"];
    assert_eq!(rgb0["encoding"], "rgb8");
    assert_eq!(rgb0["bytes"], 224 * 224 * 3);
    assert_eq!(v["images"]["/cam0/depth"]["encoding"], "32FC1");
    assert_eq!(v["images"]["/cam0/segmentation"]["encoding"], "mono8");
    assert_eq!(v["scene_updates"], written.len());
    assert!(v["metadata"]["farm"]["job_spec"]
        .as_str()
        .unwrap()
        .contains("\"seed\":9"));
}
