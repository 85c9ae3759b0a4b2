//! Writing one shard.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use prost::Message;

use farm_schemas::convert::scenario_to_pb;
use farm_schemas::pb::{self, farm as fpb, foxglove as fox};
use farm_schemas::{ScenarioLabel, Scene};

use super::{Result, ShardError};
use crate::render::{ScenarioImages, ViewGeometry};
use farm_dataset::layout::{BLOCKS_TOPIC, METADATA_NAME, SCENARIO_TOPIC, STEP_NS};
use farm_dataset::AtomicFile;

/// Uncompressed bytes per MCAP chunk: big enough for zstd to find redundancy across a few
/// scenarios, small enough that a reader decompresses one chunk at a time in bounded memory.
pub const CHUNK_BYTES: u64 = 4 << 20;

/// What a finished shard holds.
#[derive(Debug, Clone, PartialEq)]
pub struct ShardInfo {
    /// Where it was written.
    pub path: PathBuf,
    /// File size.
    pub bytes: u64,
    /// Scenarios written.
    pub scenarios: u64,
    /// Of which stable (positives).
    pub positives: u64,
}

struct Cam {
    rgb: u16,
    depth: u16,
    seg: u16,
}

/// An open shard. It appears at its path only when [`ShardWriter::finish`] succeeds (written
/// through [`AtomicFile`]); dropped unfinished, it leaves nothing there.
pub struct ShardWriter {
    path: PathBuf,
    w: mcap::Writer<AtomicFile>,
    image_schema: u16,
    scenario_channel: u16,
    blocks_channel: u16,
    cams: Vec<Cam>,
    seq: u32,
    scenarios: u64,
    positives: u64,
}

fn mcap_err(path: &Path, e: mcap::McapError) -> ShardError {
    match e {
        // Kept as an I/O error so a full disk stays recognisable (retried, not quarantined).
        mcap::McapError::Io(cause) => ShardError::Io {
            path: path.display().to_string(),
            cause,
        },
        e => ShardError::Mcap {
            path: path.display().to_string(),
            message: e.to_string(),
        },
    }
}

impl ShardWriter {
    /// Creates `path` and writes the header, schemas and the metadata record (`metadata` holds
    /// e.g. the job spec and versions).
    pub fn create(path: &Path, metadata: BTreeMap<String, String>) -> Result<Self> {
        let file = AtomicFile::create(path).map_err(|cause| ShardError::Io {
            path: path.display().to_string(),
            cause,
        })?;
        let opts = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(CHUNK_BYTES))
            .profile("")
            // The data's version, not the crate's: a release that changes no data must not
            // change a shard's bytes (tests/golden.rs).
            .library(format!("farm generator {}", farm_plan::GENERATOR_VERSION));
        let mut w = opts.create(file).map_err(|e| mcap_err(path, e))?;
        let e = |e| mcap_err(path, e);
        let scenario_schema = w
            .add_schema(pb::SCENARIO_SCHEMA, "protobuf", pb::DESCRIPTOR_SET)
            .map_err(e)?;
        let image_schema = w
            .add_schema(pb::RAW_IMAGE_SCHEMA, "protobuf", pb::DESCRIPTOR_SET)
            .map_err(e)?;
        let scene_schema = w
            .add_schema(pb::SCENE_UPDATE_SCHEMA, "protobuf", pb::DESCRIPTOR_SET)
            .map_err(e)?;
        let none = BTreeMap::new();
        let scenario_channel = w
            .add_channel(scenario_schema, SCENARIO_TOPIC, "protobuf", &none)
            .map_err(e)?;
        let blocks_channel = w
            .add_channel(scene_schema, BLOCKS_TOPIC, "protobuf", &none)
            .map_err(e)?;
        w.write_metadata(&mcap::records::Metadata {
            name: METADATA_NAME.into(),
            metadata,
        })
        .map_err(e)?;
        Ok(ShardWriter {
            path: path.to_path_buf(),
            w,
            image_schema,
            scenario_channel,
            blocks_channel,
            cams: Vec::new(),
            seq: 0,
            scenarios: 0,
            positives: 0,
        })
    }

    fn cam(&mut self, k: usize) -> Result<&Cam> {
        while self.cams.len() <= k {
            let i = self.cams.len();
            let none = BTreeMap::new();
            let mut add = |kind: &str| {
                self.w
                    .add_channel(
                        self.image_schema,
                        &format!("/cam{i}/{kind}"),
                        "protobuf",
                        &none,
                    )
                    .map_err(|e| mcap_err(&self.path, e))
            };
            let cam = Cam {
                rgb: add("rgb")?,
                depth: add("depth")?,
                seg: add("segmentation")?,
            };
            self.cams.push(cam);
        }
        Ok(&self.cams[k])
    }

    fn put(&mut self, channel: u16, time: u64, data: &[u8]) -> Result<()> {
        self.seq += 1;
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: self.seq,
            log_time: time,
            publish_time: time,
        };
        self.w
            .write_to_known_channel(&header, data)
            .map_err(|e| mcap_err(&self.path, e))
    }

    /// Appends one scenario: its message, its images and its blocks, all at the next step.
    pub fn write(
        &mut self,
        label: &ScenarioLabel,
        scene: &Scene,
        split: fpb::Split,
        job_seed: u64,
        views: &[ViewGeometry],
        images: &ScenarioImages,
    ) -> Result<()> {
        if images.rgb.len() != views.len() {
            return Err(ShardError::Content {
                path: self.path.display().to_string(),
                message: format!("{} RGB images for {} views", images.rgb.len(), views.len()),
            });
        }
        // The timeline position is the scenario's index in the shard: deterministic, and a
        // viewer steps through scenarios one by one.
        let time = self.scenarios * STEP_NS;
        let mut msg = scenario_to_pb(label, scene);
        msg.split = split as i32;
        msg.job_seed = job_seed;
        let r = &images.randomization;
        msg.randomization = Some(fpb::Randomization {
            block_rgba: r.block_rgba.iter().flatten().copied().collect(),
            table_texture: r.table_texture.as_str().into(),
            table_colors: r.table_colors.iter().flatten().copied().collect(),
            table_period: r.table_period,
            lights: r
                .lights
                .iter()
                .map(|l| fpb::Light {
                    position: l.position.to_vec(),
                    intensity: l.intensity,
                })
                .collect(),
        });
        msg.cameras = views
            .iter()
            .enumerate()
            .map(|(k, v)| fpb::Camera {
                topic_prefix: format!("/cam{k}"),
                width: v.width,
                height: v.height,
                fx: v.intrinsics.fx,
                fy: v.intrinsics.fy,
                cx: v.intrinsics.cx,
                cy: v.intrinsics.cy,
                world_from_camera: v.camera.world_from_camera().to_vec(),
            })
            .collect();
        let stable = label.agnostic.stable;
        self.put(self.scenario_channel, time, &msg.encode_to_vec())?;
        for (k, v) in views.iter().enumerate() {
            let (w, h) = (v.width, v.height);
            let stamp = Some(prost_types::Timestamp {
                seconds: self.scenarios as i64,
                nanos: 0,
            });
            let image = |encoding: &str, step: u32, data: Vec<u8>| fox::RawImage {
                timestamp: stamp,
                frame_id: format!("cam{k}"),
                width: w,
                height: h,
                encoding: encoding.into(),
                step,
                data,
            };
            let rgb = image("rgb8", 3 * w, images.rgb[k].clone()).encode_to_vec();
            let depth_bytes: Vec<u8> = v.depth.iter().flat_map(|d| d.to_le_bytes()).collect();
            let depth = image("32FC1", 4 * w, depth_bytes).encode_to_vec();
            let seg = image("mono8", w, v.segmentation.clone()).encode_to_vec();
            let (c_rgb, c_depth, c_seg) = {
                let c = self.cam(k)?;
                (c.rgb, c.depth, c.seg)
            };
            self.put(c_rgb, time, &rgb)?;
            self.put(c_depth, time, &depth)?;
            self.put(c_seg, time, &seg)?;
        }
        let update = blocks_update(
            label,
            scene,
            &images.randomization.block_rgba,
            self.scenarios,
        );
        self.put(self.blocks_channel, time, &update.encode_to_vec())?;
        self.scenarios += 1;
        self.positives += u64::from(stable);
        Ok(())
    }

    /// Writes the summary and footer, syncs the file and puts it at its path; errors are
    /// reported, not swallowed.
    pub fn finish(mut self) -> Result<ShardInfo> {
        self.w.finish().map_err(|e| mcap_err(&self.path, e))?;
        let io = |cause| ShardError::Io {
            path: self.path.display().to_string(),
            cause,
        };
        let bytes = self.w.into_inner().commit().map_err(io)?;
        Ok(ShardInfo {
            path: self.path.clone(),
            bytes,
            scenarios: self.scenarios,
            positives: self.positives,
        })
    }
}

/// The blocks as cubes, the target highlighted by an entity id of its own.
fn blocks_update(
    label: &ScenarioLabel,
    scene: &Scene,
    rgba: &[[f32; 4]],
    step: u64,
) -> fox::SceneUpdate {
    let stamp = Some(prost_types::Timestamp {
        seconds: step as i64,
        nanos: 0,
    });
    let cubes = scene
        .blocks
        .iter()
        .enumerate()
        .map(|(k, b)| {
            let c = rgba.get(k).copied().unwrap_or([0.8, 0.8, 0.8, 1.0]);
            fox::CubePrimitive {
                pose: Some(fox::Pose {
                    position: Some(fox::Vector3 {
                        x: b.position[0],
                        y: b.position[1],
                        z: b.position[2],
                    }),
                    orientation: Some(fox::Quaternion {
                        w: b.quaternion[0],
                        x: b.quaternion[1],
                        y: b.quaternion[2],
                        z: b.quaternion[3],
                    }),
                }),
                size: Some(fox::Vector3 {
                    x: b.size[0],
                    y: b.size[1],
                    z: b.size[2],
                }),
                color: Some(fox::Color {
                    r: f64::from(c[0]),
                    g: f64::from(c[1]),
                    b: f64::from(c[2]),
                    a: f64::from(c[3]),
                }),
            }
        })
        .collect();
    fox::SceneUpdate {
        deletions: vec![fox::SceneEntityDeletion {
            timestamp: stamp,
            r#type: 1,
            id: String::new(),
        }],
        entities: vec![fox::SceneEntity {
            timestamp: stamp,
            frame_id: "world".into(),
            id: format!("scene{}-target{}", label.scene.0, label.target),
            lifetime: None,
            frame_locked: false,
            metadata: vec![fox::KeyValuePair {
                key: "target".into(),
                value: label.target.to_string(),
            }],
            cubes,
        }],
    }
}
