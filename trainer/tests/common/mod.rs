//! The rendered smoke dataset the trainer's tests read, built with the worker's real pipeline.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;

use farm_plan::render_config::RenderConfig;
use farm_plan::shard_plan::DatasetConfig;
use farm_plan::split::SplitConfig;
use farm_plan::Preset;
use farm_worker::generate::build;

/// Builds the smoke preset (job seed `seed`) with `side`-px views and `per_shard` scenarios per
/// shard into a temporary directory; returns the directory (keep it alive) and the dataset root.
pub fn smoke_dataset(seed: u64, side: u32, per_shard: usize) -> (tempfile::TempDir, PathBuf) {
    smoke_dataset_with(seed, side, per_shard, |_| {})
}

/// [`smoke_dataset`] with the spec changed by `edit` first.
pub fn smoke_dataset_with(
    seed: u64,
    side: u32,
    per_shard: usize,
    edit: impl FnOnce(&mut farm_plan::GenSpec),
) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ds");
    let mut spec = Preset::Smoke.spec();
    spec.seed = seed;
    edit(&mut spec);
    let cfg = DatasetConfig {
        render: RenderConfig {
            width: side,
            height: side,
            ..RenderConfig::default()
        },
        split: SplitConfig::default(),
        scenarios_per_shard: per_shard,
        shard_target_bytes: u64::MAX,
        threads: 2,
    };
    build(&spec, &cfg, &out).unwrap();
    (dir, out)
}
