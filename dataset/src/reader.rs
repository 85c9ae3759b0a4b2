//! Reading shards. [`ShardFile`] checks the whole file first (magic, footer, summary and
//! data-section CRCs, then chunk CRCs while streaming), so a flipped byte or a truncated file is
//! an error naming the file before any sample is handed out. [`ShardFile::steps`] streams one
//! scenario's messages at a time: memory is the file plus one chunk plus one scenario, whatever
//! the shard holds; a reader that only wants some scenarios skips decoding the others.

use std::collections::BTreeMap;
use std::path::Path;

use prost::Message;

use farm_schemas::convert::scenario_from_pb;
use farm_schemas::pb::{farm as fpb, foxglove as fox};
use farm_schemas::{Block, ScenarioLabel};

use crate::error::{io, DatasetError, Result};
use crate::integrity::{check_mcap_crcs, sha256_hex};
use crate::layout::{METADATA_NAME, SCENARIO_TOPIC};
use crate::store::Store;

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

/// A shard held in memory and verified.
#[derive(Debug)]
pub struct ShardFile {
    path: String,
    bytes: Vec<u8>,
    summary: mcap::Summary,
}

impl ShardFile {
    /// Reads and verifies `path`; with `expect_sha256` the file must also hash to it.
    pub fn open(path: &Path, expect_sha256: Option<&str>) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(io(path))?;
        Self::checked(path.display().to_string(), bytes, expect_sha256)
    }

    /// Fetches shard `rel` of a dataset root whole (a file, or one GET) and verifies it.
    pub fn fetch(store: &Store, rel: &str, expect_sha256: Option<&str>) -> Result<Self> {
        let bytes = store.read(rel)?;
        Self::checked(store.shown(rel), bytes, expect_sha256)
    }

    fn checked(shown: String, bytes: Vec<u8>, expect_sha256: Option<&str>) -> Result<Self> {
        if let Some(want) = expect_sha256 {
            let actual = sha256_hex(&bytes);
            if actual != want {
                return Err(DatasetError::Checksum {
                    path: shown,
                    expected: want.to_string(),
                    actual,
                });
            }
        }
        Self::from_bytes(shown, bytes)
    }

    /// Verifies a shard already in memory; `path` names it in errors.
    pub fn from_bytes(path: String, bytes: Vec<u8>) -> Result<Self> {
        check_mcap_crcs(&path, &bytes)?;
        let summary = mcap::Summary::read(&bytes)
            .map_err(|e| DatasetError::Mcap {
                path: path.clone(),
                message: format!("{e} (truncated or unfinished?)"),
            })?
            .ok_or_else(|| DatasetError::Mcap {
                path: path.clone(),
                message: "no summary section (truncated or unfinished)".into(),
            })?;
        Ok(ShardFile {
            path,
            bytes,
            summary,
        })
    }

    /// The file, as named in errors.
    pub fn path(&self) -> &str {
        &self.path
    }

    /// File size.
    pub fn len_bytes(&self) -> u64 {
        self.bytes.len() as u64
    }

    /// The `farm` metadata record (job spec, versions, split).
    pub fn metadata(&self) -> Result<BTreeMap<String, String>> {
        for index in &self.summary.metadata_indexes {
            if index.name == METADATA_NAME {
                let m = mcap::read::metadata(&self.bytes, index).map_err(|e| self.mcap(e))?;
                return Ok(m.metadata);
            }
        }
        Err(self.content(format!("no {METADATA_NAME:?} metadata record")))
    }

    /// Streams the scenarios, one step at a time, in timeline order.
    pub fn steps(&self) -> Result<Steps<'_>> {
        let stream = mcap::MessageStream::new_with_options(
            &self.bytes,
            mcap::read::Options::ValidateChunkCrcs.into(),
        )
        .map_err(|e| self.mcap(e))?;
        Ok(Steps {
            file: self,
            stream,
            pending: None,
            seen: 0,
            index: 0,
            last_time: None,
            done: false,
        })
    }

    /// Every scenario, decoded.
    pub fn samples(&self) -> Result<Vec<ShardSample>> {
        self.steps()?
            .map(|s| s.and_then(|s| s.decode(&self.path)))
            .collect()
    }

    fn mcap(&self, e: mcap::McapError) -> DatasetError {
        DatasetError::Mcap {
            path: self.path.clone(),
            message: e.to_string(),
        }
    }

    fn content(&self, message: String) -> DatasetError {
        DatasetError::Content {
            path: self.path.clone(),
            message,
        }
    }
}

/// Reads every scenario of the shard at `path` (verified), in timeline order.
pub fn read_shard(path: &Path) -> Result<Vec<ShardSample>> {
    ShardFile::open(path, None)?.samples()
}

/// What a camera topic carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum ImageKind {
    /// `/camK/rgb`.
    Rgb,
    /// `/camK/depth`.
    Depth,
    /// `/camK/segmentation`.
    Segmentation,
}

/// One scenario's raw messages, not yet decoded.
#[derive(Debug, Clone)]
pub struct Step {
    /// Position in the shard (0-based).
    pub index: u64,
    /// Its log time.
    pub log_time: u64,
    /// Encoded `farm.v1.Scenario`.
    pub scenario: Option<Vec<u8>>,
    /// Encoded `foxglove.RawImage`s by (camera, kind).
    pub images: BTreeMap<(usize, ImageKind), Vec<u8>>,
}

impl Step {
    /// Decodes the step's labels only, leaving its images encoded: what a reader that counts
    /// labels needs. `path` names the shard in errors.
    pub fn label(&self, path: &str) -> Result<ScenarioLabel> {
        let msg = self.scenario_message(path)?;
        Ok(scenario_from_pb(path, &msg)?.0)
    }

    fn scenario_message(&self, path: &str) -> Result<fpb::Scenario> {
        let content = |message: String| DatasetError::Content {
            path: path.to_string(),
            message,
        };
        let time = self.log_time;
        let raw = self
            .scenario
            .as_ref()
            .ok_or_else(|| content(format!("step {time} has images but no {SCENARIO_TOPIC}")))?;
        fpb::Scenario::decode(raw.as_slice())
            .map_err(|e| content(format!("{SCENARIO_TOPIC} at {time}: {e}")))
    }

    /// Decodes and validates the step; `path` names the shard in errors.
    pub fn decode(&self, path: &str) -> Result<ShardSample> {
        let content = |message: String| DatasetError::Content {
            path: path.to_string(),
            message,
        };
        let time = self.log_time;
        let msg = self.scenario_message(path)?;
        let (label, blocks) = scenario_from_pb(path, &msg)?;
        let mut views = Vec::with_capacity(msg.cameras.len());
        for (k, cam) in msg.cameras.iter().enumerate() {
            let take = |kind: ImageKind| -> Result<fox::RawImage> {
                let bytes = self.images.get(&(k, kind)).ok_or_else(|| {
                    content(format!("step {time}: /cam{k} {kind:?} image missing"))
                })?;
                fox::RawImage::decode(bytes.as_slice())
                    .map_err(|e| content(format!("step {time}: /cam{k} {kind:?}: {e}")))
            };
            let (rgb, depth, seg) = (
                take(ImageKind::Rgb)?,
                take(ImageKind::Depth)?,
                take(ImageKind::Segmentation)?,
            );
            let (w, h) = (rgb.width, rgb.height);
            let n = (w as usize).saturating_mul(h as usize);
            let sizes_ok = (w, h) == (cam.width, cam.height)
                && (depth.width, depth.height, seg.width, seg.height) == (w, h, w, h)
                && rgb.encoding == "rgb8"
                && depth.encoding == "32FC1"
                && seg.encoding == "mono8"
                && rgb.data.len() == 3 * n
                && depth.data.len() == 4 * n
                && seg.data.len() == n;
            if !sizes_ok {
                return Err(content(format!(
                    "step {time}: /cam{k} images do not match the camera's {}x{} rgb8/32FC1/mono8",
                    cam.width, cam.height
                )));
            }
            views.push(ViewImages {
                width: w,
                height: h,
                rgb: rgb.data,
                depth: depth
                    .data
                    .chunks_exact(4)
                    .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                    .collect(),
                segmentation: seg.data,
            });
        }
        if let Some(k) = self
            .images
            .keys()
            .map(|(k, _)| *k)
            .find(|k| *k >= views.len())
        {
            return Err(content(format!(
                "step {time}: images for /cam{k}, but the scenario lists {} cameras",
                views.len()
            )));
        }
        Ok(ShardSample {
            label,
            blocks,
            message: msg,
            views,
        })
    }
}

/// Streaming iterator over a shard's steps; see [`ShardFile::steps`].
pub struct Steps<'a> {
    file: &'a ShardFile,
    stream: mcap::MessageStream<'a>,
    pending: Option<mcap::Message<'a>>,
    seen: u64,
    index: u64,
    last_time: Option<u64>,
    done: bool,
}

impl Steps<'_> {
    fn add(&self, step: &mut Step, m: mcap::Message<'_>) -> Result<()> {
        let topic = m.channel.topic.as_str();
        if topic == SCENARIO_TOPIC {
            if step.scenario.is_some() {
                return Err(self.file.content(format!(
                    "step {}: two {SCENARIO_TOPIC} messages",
                    m.log_time
                )));
            }
            step.scenario = Some(m.data.into_owned());
        } else if let Some(rest) = topic.strip_prefix("/cam") {
            let bad = || self.file.content(format!("unexpected topic {topic}"));
            let (k, kind) = rest.split_once('/').ok_or_else(bad)?;
            let k: usize = k.parse().map_err(|_| bad())?;
            let kind = match kind {
                "rgb" => ImageKind::Rgb,
                "depth" => ImageKind::Depth,
                "segmentation" => ImageKind::Segmentation,
                _ => return Err(bad()),
            };
            step.images.insert((k, kind), m.data.into_owned());
        }
        Ok(())
    }

    fn next_step(&mut self) -> Result<Option<Step>> {
        let first = match self.pending.take() {
            Some(m) => m,
            None => match self.stream.next() {
                None => return self.finish().map(|()| None),
                Some(m) => {
                    self.seen += 1;
                    m.map_err(|e| self.file.mcap(e))?
                }
            },
        };
        let time = first.log_time;
        if self.last_time.is_some_and(|t| t >= time) {
            return Err(self
                .file
                .content(format!("log times out of order at {time}")));
        }
        self.last_time = Some(time);
        let mut step = Step {
            index: self.index,
            log_time: time,
            scenario: None,
            images: BTreeMap::new(),
        };
        self.add(&mut step, first)?;
        loop {
            match self.stream.next() {
                None => break,
                Some(m) => {
                    let m = m.map_err(|e| self.file.mcap(e))?;
                    self.seen += 1;
                    if m.log_time != time {
                        self.pending = Some(m);
                        break;
                    }
                    self.add(&mut step, m)?;
                }
            }
        }
        self.index += 1;
        Ok(Some(step))
    }

    fn finish(&mut self) -> Result<()> {
        let expected = self.file.summary.stats.as_ref().map(|s| s.message_count);
        match expected {
            Some(n) if n != self.seen => Err(DatasetError::Mcap {
                path: self.file.path.clone(),
                message: format!(
                    "summary counts {n} messages, the data section holds {}",
                    self.seen
                ),
            }),
            _ => Ok(()),
        }
    }
}

impl Iterator for Steps<'_> {
    type Item = Result<Step>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        match self.next_step() {
            Ok(Some(s)) => Some(Ok(s)),
            Ok(None) => {
                self.done = true;
                None
            }
            Err(e) => {
                self.done = true;
                Some(Err(e))
            }
        }
    }
}
