//! Reading a shard back: every scenario with its label, blocks, cameras and images. MCAP's
//! chunk CRCs are checked, so a flipped byte or a truncated file is an error naming the file.

use std::collections::BTreeMap;
use std::path::Path;

use prost::Message;

use farm_schemas::convert::scenario_from_pb;
use farm_schemas::pb::{farm as fpb, foxglove as fox};
use farm_schemas::{Block, ScenarioLabel};

use super::{Result, ShardError, SCENARIO_TOPIC};

/// One view's images.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewImages {
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// rgb8, row-major from the top.
    pub rgb: Vec<u8>,
    /// Metres along the optical axis.
    pub depth: Vec<f32>,
    /// 0 = background, k + 1 = block k.
    pub segmentation: Vec<u8>,
}

/// One scenario read from a shard.
#[derive(Debug, Clone, PartialEq)]
pub struct ShardSample {
    /// The labels.
    pub label: ScenarioLabel,
    /// The settled blocks.
    pub blocks: Vec<Block>,
    /// The full message (split, randomisation, cameras).
    pub message: fpb::Scenario,
    /// Per view, in camera order.
    pub views: Vec<ViewImages>,
}

#[derive(Default)]
struct Partial {
    scenario: Option<fpb::Scenario>,
    images: BTreeMap<(usize, String), fox::RawImage>,
}

/// Reads every scenario of the shard at `path`, in timeline order.
pub fn read_shard(path: &Path) -> Result<Vec<ShardSample>> {
    let shown = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| ShardError::Io {
        path: shown.clone(),
        source,
    })?;
    let content = |message: String| ShardError::Content {
        path: shown.clone(),
        message,
    };
    let mcap_err = |message: String| ShardError::Mcap {
        path: shown.clone(),
        message,
    };
    // A shard is complete only with its summary and footer: a truncated or unfinished file
    // has none (streaming alone would silently yield the messages before the cut).
    let summary = mcap::Summary::read(&bytes)
        .map_err(|e| mcap_err(format!("{e} (truncated or unfinished?)")))?
        .ok_or_else(|| mcap_err("no summary section (truncated or unfinished)".into()))?;
    let expected = summary.stats.as_ref().map(|s| s.message_count);
    let mut seen = 0u64;
    let stream = mcap::MessageStream::new_with_options(
        &bytes,
        mcap::read::Options::ValidateChunkCrcs.into(),
    )
    .map_err(|e| ShardError::Mcap {
        path: shown.clone(),
        message: e.to_string(),
    })?;
    let mut steps: BTreeMap<u64, Partial> = BTreeMap::new();
    for m in stream {
        let m = m.map_err(|e| mcap_err(e.to_string()))?;
        seen += 1;
        let topic = m.channel.topic.as_str();
        let step = steps.entry(m.log_time).or_default();
        if topic == SCENARIO_TOPIC {
            let s = fpb::Scenario::decode(m.data.as_ref())
                .map_err(|e| content(format!("{topic} at {}: {e}", m.log_time)))?;
            step.scenario = Some(s);
        } else if let Some(rest) = topic.strip_prefix("/cam") {
            let (k, kind) = rest
                .split_once('/')
                .ok_or_else(|| content(format!("unexpected topic {topic}")))?;
            let k: usize = k
                .parse()
                .map_err(|_| content(format!("unexpected topic {topic}")))?;
            let img = fox::RawImage::decode(m.data.as_ref())
                .map_err(|e| content(format!("{topic} at {}: {e}", m.log_time)))?;
            step.images.insert((k, kind.to_string()), img);
        }
    }
    if let Some(n) = expected {
        if n != seen {
            return Err(mcap_err(format!(
                "summary counts {n} messages, the data section holds {seen}"
            )));
        }
    }
    let mut out = Vec::with_capacity(steps.len());
    for (time, mut p) in steps {
        let msg = p
            .scenario
            .take()
            .ok_or_else(|| content(format!("step {time} has images but no {SCENARIO_TOPIC}")))?;
        let (label, blocks) = scenario_from_pb(&shown, &msg)?;
        let mut views = Vec::with_capacity(msg.cameras.len());
        for k in 0..msg.cameras.len() {
            let mut take = |kind: &str| {
                p.images
                    .remove(&(k, kind.to_string()))
                    .ok_or_else(|| content(format!("step {time}: /cam{k}/{kind} missing")))
            };
            let (rgb, depth, seg) = (take("rgb")?, take("depth")?, take("segmentation")?);
            let n = (rgb.width * rgb.height) as usize;
            if rgb.data.len() != 3 * n || depth.data.len() != 4 * n || seg.data.len() != n {
                return Err(content(format!(
                    "step {time}: /cam{k} image sizes do not match {}x{}",
                    rgb.width, rgb.height
                )));
            }
            views.push(ViewImages {
                width: rgb.width,
                height: rgb.height,
                rgb: rgb.data,
                depth: depth
                    .data
                    .chunks_exact(4)
                    .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                    .collect(),
                segmentation: seg.data,
            });
        }
        out.push(ShardSample {
            label,
            blocks,
            message: msg,
            views,
        });
    }
    Ok(out)
}
