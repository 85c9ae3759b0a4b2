//! `farm bench write`: shard write throughput on real renders — scenarios rendered once, then
//! written (encode, zstd, CRCs, fsync) several times; rendering is not timed.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use serde::Serialize;

use farm_schemas::pb::farm::Split;

use crate::error::Result;
use farm_plan::render_config::RenderConfig;
use farm_plan::spec::Preset;
use farm_plan::SceneOutcome;
use farm_worker::label_source;
use farm_worker::render::Renderer;

use farm_worker::shard::ShardWriter;

/// What the write benchmark measured.
#[derive(Debug, Clone, Serialize)]
pub struct WriteBench {
    /// Scenarios per pass.
    pub samples: usize,
    /// Passes.
    pub passes: usize,
    /// Scenarios written per second (one thread).
    pub samples_per_s: f64,
    /// MB/s of raw image payload (rgb8 + f32 depth + mono8).
    pub payload_mbps: f64,
    /// Bytes on disk per scenario.
    pub disk_bytes_per_sample: f64,
}

/// Renders up to `samples` demo scenarios, then writes them `passes` times into shards in `dir`.
pub fn write(dir: &Path, samples: usize, passes: usize) -> Result<WriteBench> {
    let spec = Preset::Demo.spec();
    let renderer = Renderer::new(RenderConfig::default())?;
    let mut rendered = Vec::new();
    for src in spec.scenes().iter().step_by(5) {
        if rendered.len() >= samples {
            break;
        }
        if let SceneOutcome::Labelled {
            scene, scenarios, ..
        } = label_source(&spec, src)
        {
            let mut sr = renderer.scene(spec.seed, &scene)?;
            for l in scenarios.iter().take(3) {
                let images = sr.scenario(l.target);
                rendered.push((l.clone(), scene.clone(), sr.views.clone(), images));
            }
        }
    }
    let payload: usize = rendered
        .iter()
        .map(|(_, _, views, images)| {
            images.rgb.iter().map(Vec::len).sum::<usize>()
                + views
                    .iter()
                    .map(|v| 4 * v.depth.len() + v.segmentation.len())
                    .sum::<usize>()
        })
        .sum();
    let t = Instant::now();
    let mut disk = 0u64;
    for pass in 0..passes.max(1) {
        let path = dir.join(format!("bench-{pass}.mcap"));
        let mut w = ShardWriter::create(&path, BTreeMap::new())?;
        for (l, scene, views, images) in &rendered {
            w.write(l, scene, Split::Train, spec.seed, views, images)?;
        }
        disk += w.finish()?.bytes;
        let _ = std::fs::remove_file(&path);
    }
    let s = t.elapsed().as_secs_f64();
    let passes = passes.max(1);
    let n = rendered.len();
    Ok(WriteBench {
        samples: n,
        passes,
        samples_per_s: (n * passes) as f64 / s,
        payload_mbps: (payload * passes) as f64 / 1e6 / s,
        disk_bytes_per_sample: disk as f64 / (n * passes).max(1) as f64,
    })
}
