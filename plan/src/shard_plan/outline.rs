//! The cut of a split plan into shards as positions, not copies: each split's scenes in
//! writing order (4 bytes a scene) and per shard where it starts and how many scenarios it
//! holds. A shard's scenes and labels are read back only when it is written ([`ShardPlan::task`]),
//! so a coordinator holds no label of a job it has planned.

use farm_schemas::rng::Stream;
use farm_schemas::{ScenarioLabel, Scene, SceneKind};

use super::{ShardScene, ShardTask, EST_BYTES_PER_VIEW};
use crate::error::{PlanError, Result};
use crate::split::slots::{Scenarios, SlotSplit};
use crate::split::Split;

/// One shard of the plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ShardOutline {
    /// Its split.
    pub split: Split,
    /// Shard number within the split.
    pub index: u32,
    /// Position in the split's writing order of its first scene.
    first: u32,
    /// Kept scenarios of that scene already in the shard before.
    skip: u32,
    /// Scenarios it holds.
    pub scenarios: u32,
}

impl ShardOutline {
    /// Path relative to the dataset root, e.g. `train/shard-00003.mcap`.
    pub fn path(&self) -> String {
        format!("{}/shard-{:05}.mcap", self.split.as_str(), self.index)
    }
}

/// Every shard of a job, in writing order (train's, then val's, then test's).
#[derive(Debug, Clone, PartialEq)]
pub struct ShardPlan {
    /// Per split, the slots of its scenes with kept scenarios, in writing order.
    order: [Vec<u32>; 3],
    /// The shards.
    pub shards: Vec<ShardOutline>,
}

/// Settings of the cut (from [`super::DatasetConfig`]).
#[derive(Clone, Copy)]
pub struct Cut<'a> {
    /// Most scenarios per shard.
    pub scenarios_per_shard: usize,
    /// Target shard size (bytes).
    pub shard_target_bytes: u64,
    /// Views of a scene kind.
    pub views: &'a dyn Fn(SceneKind) -> u32,
}

impl std::fmt::Debug for Cut<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Cut")
            .field("scenarios_per_shard", &self.scenarios_per_shard)
            .field("shard_target_bytes", &self.shard_target_bytes)
            .finish_non_exhaustive()
    }
}

/// Cuts each split's kept scenarios into shards. Scenes enter shards in a seeded random order
/// (each scene's scenarios stay together, sharing one render set-up), so shards mix scene types
/// and a reader's shuffle window of a few shards already sees the whole distribution. `kind`
/// gives a slot's scene kind (its views bound the shard's size).
pub fn outline(
    seed: u64,
    src: &dyn Scenarios,
    split: &SlotSplit,
    kind: &dyn Fn(usize) -> SceneKind,
    cut: Cut<'_>,
) -> ShardPlan {
    let mut plan = ShardPlan {
        order: [Vec::new(), Vec::new(), Vec::new()],
        shards: Vec::new(),
    };
    for (s, name) in Split::ALL.iter().enumerate() {
        let mut order: Vec<(u64, u32, u32)> = Vec::new();
        for slot in 0..src.slots() {
            if split.split(slot) != Some(*name) {
                continue;
            }
            let kept = split.kept_targets(src, slot).len() as u32;
            if kept > 0 {
                let id = src.id(slot);
                let h = Stream::from_words(&[seed, id.0, 0x5a4d]).next_u64();
                order.push((h, slot as u32, kept));
            }
        }
        // Ids ascend with the slot, so a tie orders by id.
        order.sort_unstable();
        let mut index = 0u32;
        let mut start: Option<(u32, u32)> = None;
        let mut in_shard = 0u32;
        let mut cap = usize::MAX;
        for (pos, &(_, slot, kept)) in order.iter().enumerate() {
            let views = u64::from((cut.views)(kind(slot as usize)).max(1));
            let by_bytes = cut.shard_target_bytes / (views * EST_BYTES_PER_VIEW);
            cap = cap
                .min((by_bytes as usize).max(1))
                .min(cut.scenarios_per_shard.max(1));
            for j in 0..kept {
                start.get_or_insert((pos as u32, j));
                in_shard += 1;
                if in_shard as usize >= cap {
                    push(&mut plan.shards, *name, &mut index, start.take(), in_shard);
                    in_shard = 0;
                    cap = usize::MAX;
                }
            }
        }
        push(&mut plan.shards, *name, &mut index, start, in_shard);
        plan.order[s] = order.into_iter().map(|(_, slot, _)| slot).collect();
    }
    plan
}

/// Closes a shard that starts at `start` (nothing when none was opened).
fn push(
    shards: &mut Vec<ShardOutline>,
    split: Split,
    index: &mut u32,
    start: Option<(u32, u32)>,
    scenarios: u32,
) {
    if let Some((first, skip)) = start {
        shards.push(ShardOutline {
            split,
            index: *index,
            first,
            skip,
            scenarios,
        });
        *index += 1;
    }
}

impl ShardPlan {
    /// Shard `i`'s scenes: (slot, kept targets in the shard), in writing order.
    pub fn parts(
        &self,
        src: &dyn Scenarios,
        split: &SlotSplit,
        i: usize,
    ) -> Vec<(usize, Vec<u32>)> {
        let Some(sh) = self.shards.get(i) else {
            return Vec::new();
        };
        let order = &self.order[sh.split as usize];
        let mut left = sh.scenarios as usize;
        let mut skip = sh.skip as usize;
        let mut out = Vec::new();
        for &slot in order.iter().skip(sh.first as usize) {
            if left == 0 {
                break;
            }
            let targets = split.kept_targets(src, slot as usize);
            let take: Vec<u32> = targets.into_iter().skip(skip).take(left).collect();
            left -= take.len();
            skip = 0;
            out.push((slot as usize, take));
        }
        out
    }

    /// Shard `i` as a task: its scenes and labels read with `fetch` (a slot's settled scene
    /// and labels). Errors name the scene a fetch could not give or whose labels lack a
    /// target.
    pub fn task(
        &self,
        src: &dyn Scenarios,
        split: &SlotSplit,
        i: usize,
        fetch: &mut dyn FnMut(usize) -> Result<(Scene, Vec<ScenarioLabel>)>,
    ) -> Result<ShardTask> {
        let sh = self.shards.get(i).ok_or_else(|| {
            PlanError::config(
                "shard",
                format!("no shard {i} in a plan of {}", self.shards.len()),
            )
        })?;
        let mut scenes = Vec::new();
        for (slot, targets) in self.parts(src, split, i) {
            let (scene, mut labels) = fetch(slot)?;
            let mut kept = Vec::with_capacity(targets.len());
            for t in targets {
                let at = labels.iter().position(|l| l.target == t).ok_or_else(|| {
                    PlanError::config(
                        "labels",
                        format!("scene {} has no label for target {t}", scene.id.0),
                    )
                })?;
                kept.push(labels.swap_remove(at));
            }
            scenes.push(ShardScene {
                scene,
                labels: kept,
            });
        }
        Ok(ShardTask {
            split: sh.split,
            index: sh.index,
            path: sh.path(),
            scenes,
        })
    }
}
