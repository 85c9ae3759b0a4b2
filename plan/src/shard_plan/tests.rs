//! The shard planner against the first one: the same shards, scene parts and labels, in the
//! same order, for caps that cut scenes in two and with balancing on.

use super::*;
use crate::split::{plan, Balance, SplitPlan};
use farm_schemas::rng::Stream;
use farm_schemas::{AgnosticLabel, ExtractionModel, SceneKey, SceneKind};

/// The first shard planner, kept as the oracle: copies of every scene and label.
fn first_plan_shards(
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

fn scenes(n: u64, seed: u64) -> LabelledScenes {
    let mut r = Stream::from_words(&[seed, 0x7e57]);
    let mut out = LabelledScenes::new();
    for i in 0..n {
        let kind = SceneKind::ALL[r.below(3) as usize];
        let key = SceneKey {
            kind,
            param: 2,
            ordinal: i as u32,
        };
        let blocks = r.below(7) as u32; // some scenes with none
        let p = r.uniform();
        let labels = (0..blocks)
            .map(|target| ScenarioLabel {
                scene: SceneId(i),
                key,
                name: None,
                target,
                num_blocks: blocks,
                agnostic: AgnosticLabel {
                    stable: r.uniform() < p,
                    max_corner_displacement_m: 0.0,
                    peak_dv_mps: 0.0,
                    effect: Vec::new(),
                    borderline: false,
                    p_safe: None,
                },
                skill: None,
                extraction: ExtractionModel::default(),
                cross_check: None,
            })
            .collect();
        let scene = Scene {
            id: SceneId(i),
            key,
            name: None,
            blocks: Vec::new(),
        };
        out.insert(SceneId(i), (scene, labels));
    }
    out
}

#[test]
fn the_outline_cuts_the_shards_the_first_planner_cut() {
    // (scenes, scenarios per shard, target MiB, balance): caps that cut scenes in two, a
    // byte target below the scenario cap, balancing on.
    for (case, (n, per, mib, balance)) in [
        (1, 4, 128, Balance::None),
        (40, 3, 128, Balance::None),
        (300, 7, 128, Balance::Equal),
        (500, 64, 1, Balance::None),
        (800, 1, 128, Balance::Equal),
    ]
    .into_iter()
    .enumerate()
    {
        let seed = 11 + case as u64;
        let data = scenes(n, seed);
        let cfg = DatasetConfig {
            render: RenderConfig::default(),
            split: SplitConfig {
                balance,
                ..SplitConfig::default()
            },
            scenarios_per_shard: per,
            shard_target_bytes: mib << 20,
            threads: 1,
        };
        let want_plan: SplitPlan = plan(seed, &classes(&data), &cfg.split).unwrap();
        let want = first_plan_shards(seed, &data, &want_plan, &cfg);
        let (split, got) = plan_dataset(seed, &data, &cfg).unwrap();
        assert_eq!(split.stats, want_plan.stats, "case {case}");
        assert_eq!(got, want, "case {case}");
        assert!(
            case == 0 || got.len() > 2,
            "case {case}: {} shards",
            got.len()
        );
    }
}
