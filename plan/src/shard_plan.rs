//! A dataset's plan as plain functions, shared by the single-process build (`farm generate`)
//! and the coordinator (design §1): the scenario classes the split planner works on, the cut of
//! the kept scenarios into shard tasks with fixed scenario lists ([`plan_shards`]), the names
//! attempts write under, the manifest's split entries. Because a shard's content is fixed by
//! the plan, the same spec gives byte-identical shards whoever writes them.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use farm_dataset::{ShardEntry, SplitEntry};
use farm_schemas::pb::farm::Split as PbSplit;
use farm_schemas::{ScenarioLabel, Scene, SceneId};

use crate::render_config::RenderConfig;

use crate::split::{ScenarioClass, Split, SplitConfig, SplitPlan};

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

/// Cuts each split's kept scenarios into shard tasks. Scenes enter shards in a seeded random
/// order (each scene's scenarios stay together, sharing one render set-up), so shards mix scene
/// types and a reader's shuffle window of a few shards already sees the whole distribution.
pub fn plan_shards(
    seed: u64,
    scenes: &LabelledScenes,
    split_plan: &SplitPlan,
    cfg: &DatasetConfig,
) -> Vec<ShardTask> {
    let mut tasks = Vec::new();
    for split in Split::ALL {
        let kept = split_plan.kept.get(&split).cloned().unwrap_or_default();
        let mut by_scene: BTreeMap<SceneId, Vec<u32>> = BTreeMap::new();
        for (scene, target) in kept {
            by_scene.entry(scene).or_default().push(target);
        }
        let mut order: Vec<(SceneId, Vec<u32>)> = by_scene.into_iter().collect();
        order.sort_by_key(|(id, _)| {
            (
                farm_schemas::rng::Stream::from_words(&[seed, id.0, 0x5a4d]).next_u64(),
                *id,
            )
        });
        let mut index = 0u32;
        let mut cur: Vec<ShardScene> = Vec::new();
        let mut in_shard = 0usize;
        let mut cap = usize::MAX;
        let mut flush = |cur: &mut Vec<ShardScene>, index: &mut u32| {
            if cur.is_empty() {
                return;
            }
            tasks.push(ShardTask {
                split,
                index: *index,
                path: format!("{}/shard-{:05}.mcap", split.as_str(), *index),
                scenes: std::mem::take(cur),
            });
            *index += 1;
        };
        for (id, targets) in order {
            let Some((scene, labels)) = scenes.get(&id) else {
                continue;
            };
            let views = u64::from(cfg.render.views_for(scene.key.kind).max(1));
            let by_bytes = cfg.shard_target_bytes / (views * EST_BYTES_PER_VIEW);
            cap = cap
                .min((by_bytes as usize).max(1))
                .min(cfg.scenarios_per_shard.max(1));
            let mut part = ShardScene {
                scene: scene.clone(),
                labels: Vec::new(),
            };
            for t in targets {
                let Some(l) = labels.iter().find(|l| l.target == t) else {
                    continue;
                };
                part.labels.push(l.clone());
                in_shard += 1;
                if in_shard >= cap {
                    cur.push(std::mem::replace(
                        &mut part,
                        ShardScene {
                            scene: scene.clone(),
                            labels: Vec::new(),
                        },
                    ));
                    flush(&mut cur, &mut index);
                    in_shard = 0;
                    cap = usize::MAX;
                }
            }
            if !part.labels.is_empty() {
                cur.push(part);
            }
        }
        flush(&mut cur, &mut index);
    }
    tasks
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

/// The split entries of the manifest from the shards that were published.
pub fn split_entries(
    split_plan: &SplitPlan,
    shards: &[(Split, ShardEntry)],
) -> BTreeMap<String, SplitEntry> {
    let mut out = BTreeMap::new();
    for (i, split) in Split::ALL.iter().enumerate() {
        let mine: Vec<ShardEntry> = shards
            .iter()
            .filter(|(s, _)| s == split)
            .map(|(_, e)| e.clone())
            .collect();
        let st = split_plan.stats[i];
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
