//! A dataset's plan as plain functions, shared by the single-process build (`farm generate`)
//! and the coordinator (design §1): the scenario classes the split planner works on, the cut of
//! the kept scenarios into shard tasks with fixed scenario lists ([`outline`], [`plan_dataset`]), the names
//! attempts write under, the manifest's split entries. Because a shard's content is fixed by
//! the plan, the same spec gives byte-identical shards whoever writes them.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use farm_dataset::{ShardEntry, SplitEntry};
use farm_schemas::pb::farm::Split as PbSplit;
use farm_schemas::{ScenarioLabel, Scene, SceneId};

use crate::render_config::RenderConfig;

use crate::split::slots::{plan_slots, Scenarios, SlotSplit};
use crate::split::{ScenarioClass, Split, SplitConfig, SplitStats};

mod outline;
pub use outline::{outline, Cut, ShardOutline, ShardPlan};

/// Estimated bytes on disk per view of a scenario, for turning a byte target into a scenario
/// count before anything is rendered (shard contents are fixed at planning time): what the
/// demo preset's shards hold per scenario, over its views (docs/benchmarks.md "Shards").
pub const EST_BYTES_PER_VIEW: u64 = 60_000;

/// Dataset settings beyond the generation spec.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetConfig {
    /// Renderer settings.
    pub render: RenderConfig,
    /// Split settings.
    pub split: SplitConfig,
    /// Most scenarios per shard (the last shard of a split holds the rest).
    pub scenarios_per_shard: usize,
    /// Target shard size: shards hold at most `target / (views × EST_BYTES_PER_VIEW)` scenarios.
    pub shard_target_bytes: u64,
    /// Labelling threads.
    pub threads: usize,
}

/// Settled scenes with their labels, by id.
pub type LabelledScenes = BTreeMap<SceneId, (Scene, Vec<ScenarioLabel>)>;

/// One scene's part of a shard: the settled scene and the kept scenarios' labels, in order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShardScene {
    /// The settled scene.
    pub scene: Scene,
    /// Its kept scenarios.
    pub labels: Vec<ScenarioLabel>,
}

/// One shard to write: a phase-2 task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShardTask {
    /// The split.
    pub split: Split,
    /// Shard number within the split.
    pub index: u32,
    /// Path relative to the dataset root, e.g. `train/shard-00003.mcap`.
    pub path: String,
    /// The scenes, in writing order.
    pub scenes: Vec<ShardScene>,
}

impl ShardTask {
    /// Scenarios in the shard.
    pub fn scenarios(&self) -> usize {
        self.scenes.iter().map(|s| s.labels.len()).sum()
    }
}

/// The protobuf form of a split, as shards and manifests write it.
pub fn pb_split(s: Split) -> PbSplit {
    match s {
        Split::Train => PbSplit::Train,
        Split::Val => PbSplit::Val,
        Split::Test => PbSplit::Test,
    }
}

/// The scenario classes the split planner works on.
pub fn classes(scenes: &LabelledScenes) -> Vec<ScenarioClass> {
    scenes
        .values()
        .flat_map(|(_, ls)| {
            ls.iter().map(|l| ScenarioClass {
                scene: l.scene,
                target: l.target,
                stable: l.agnostic.stable,
            })
        })
        .collect()
}

/// Labelled scenes as the planners read them (a slot per scene, in id order).
#[derive(Debug, Clone)]
pub struct LabelledSlots<'a> {
    scenes: Vec<(&'a Scene, &'a [ScenarioLabel])>,
}

impl<'a> LabelledSlots<'a> {
    /// Indexes `scenes`.
    pub fn new(scenes: &'a LabelledScenes) -> Self {
        LabelledSlots {
            scenes: scenes.values().map(|(s, l)| (s, l.as_slice())).collect(),
        }
    }
}

impl Scenarios for LabelledSlots<'_> {
    fn slots(&self) -> usize {
        self.scenes.len()
    }

    fn id(&self, slot: usize) -> SceneId {
        self.scenes[slot].0.id
    }

    fn counts(&self, slot: usize) -> (u32, u32) {
        let l = self.scenes[slot].1;
        (
            l.iter().filter(|l| l.agnostic.stable).count() as u32,
            l.len() as u32,
        )
    }

    fn each(&self, slot: usize, f: &mut dyn FnMut(u32, bool)) {
        let mut l: Vec<&ScenarioLabel> = self.scenes[slot].1.iter().collect();
        l.sort_by_key(|l| l.target);
        l.dedup_by_key(|l| l.target);
        for l in l {
            f(l.target, l.agnostic.stable);
        }
    }
}

/// Plans the splits and the shard tasks of labelled `scenes` (`farm generate`: every shard's
/// scenes and labels in memory; the coordinator keeps the [`ShardPlan`] and reads them back
/// per shard).
pub fn plan_dataset(
    seed: u64,
    scenes: &LabelledScenes,
    cfg: &DatasetConfig,
) -> crate::Result<(SlotSplit, Vec<ShardTask>)> {
    let src = LabelledSlots::new(scenes);
    let split = plan_slots(seed, &src, &cfg.split)?;
    let views = |k| cfg.render.views_for(k);
    let plan = outline(
        seed,
        &src,
        &split,
        &|slot| src.scenes[slot].0.key.kind,
        Cut {
            scenarios_per_shard: cfg.scenarios_per_shard,
            shard_target_bytes: cfg.shard_target_bytes,
            views: &views,
        },
    );
    let mut tasks = Vec::with_capacity(plan.shards.len());
    for i in 0..plan.shards.len() {
        tasks.push(plan.task(&src, &split, i, &mut |slot| {
            let (scene, labels) = src.scenes[slot];
            Ok((scene.clone(), labels.to_vec()))
        })?);
    }
    Ok((split, tasks))
}

/// The temporary name a shard is written under before it is published.
pub fn temp_name(out: &Path, task_path: &str, tag: &str) -> PathBuf {
    out.join(temp_rel(task_path, tag))
}

/// [`temp_name`] relative to the dataset root (`train/.shard-00001.mcap.a1f.tmp`): hidden and
/// `.tmp`-suffixed, so readers never take it for a shard and clean-up can find it.
pub fn temp_rel(task_path: &str, tag: &str) -> String {
    match task_path.rsplit_once('/') {
        Some((dir, name)) => format!("{dir}/.{name}.{tag}.tmp"),
        None => format!(".{task_path}.{tag}.tmp"),
    }
}

/// The split entries of the manifest from the split counts and the shards that were published.
pub fn split_entries(
    stats: &[SplitStats; 3],
    shards: &[(Split, ShardEntry)],
) -> BTreeMap<String, SplitEntry> {
    let mut out = BTreeMap::new();
    for (i, split) in Split::ALL.iter().enumerate() {
        let mine: Vec<ShardEntry> = shards
            .iter()
            .filter(|(s, _)| s == split)
            .map(|(_, e)| e.clone())
            .collect();
        let st = stats[i];
        out.insert(
            split.as_str().to_string(),
            SplitEntry {
                scenes: st.scenes,
                scenarios: mine.iter().map(|s| s.scenarios).sum(),
                positives: mine.iter().map(|s| s.positives).sum(),
                dropped_by_balance: st.dropped,
                shards: mine,
            },
        );
    }
    out
}

#[cfg(test)]
mod tests;
