//! The shard layout (design §6): one scenario per step of the timeline — `/scenario`
//! (`farm.v1.Scenario`), per view `/camK/rgb`, `/camK/depth`, `/camK/segmentation`
//! (`foxglove.RawImage`: rgb8, 32FC1 metres, mono8 instance ids) and `/blocks`
//! (`foxglove.SceneUpdate`), zstd chunks, schemas embedded as FileDescriptorSets, the job spec
//! and versions in a metadata record, and no wall-clock time anywhere.

/// Topic of the scenario messages.
pub const SCENARIO_TOPIC: &str = "/scenario";
/// Topic of the blocks as a 3D scene.
pub const BLOCKS_TOPIC: &str = "/blocks";
/// Metadata record holding the job spec and versions.
pub const METADATA_NAME: &str = "farm";
/// Timeline spacing of scenarios (ns): scenario k of a shard is logged at k seconds, so a viewer
/// steps through them one by one.
pub const STEP_NS: u64 = 1_000_000_000;
