//! A whole dataset on one machine: label every scene, plan scene-disjoint splits, render the
//! kept scenarios into MCAP shards per split, and write `manifest.json` last, atomically. The
//! coordinator runs the same phases across workers; this is the single-process path and the
//! reference its output is compared with.

pub mod manifest;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use farm_schemas::pb::farm::Split as PbSplit;
use farm_schemas::{ScenarioLabel, Scene, SceneId};

pub use farm_dataset::{sha256_file, Manifest, ShardEntry, SplitEntry, MANIFEST_NAME};

use crate::error::{Result, WorkerError};
use crate::label::SceneOutcome;
use crate::render::{RenderConfig, Renderer};
use crate::run::run_scenes;
use crate::shard::ShardWriter;
use crate::spec::GenSpec;
use crate::split::{plan, ScenarioClass, Split, SplitConfig};
use crate::summary::Summary;

/// Dataset settings beyond the generation spec.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetConfig {
    /// Renderer settings.
    pub render: RenderConfig,
    /// Split settings.
    pub split: SplitConfig,
    /// Most scenarios per shard (the last shard of a split holds the rest).
    pub scenarios_per_shard: usize,
    /// Target shard size: a shard closes at the first scenario boundary once its file reaches
    /// this many bytes (overshooting by at most one compressed chunk and the summary).
    pub shard_target_bytes: u64,
    /// Labelling threads.
    pub threads: usize,
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> WorkerError + '_ {
    move |source| WorkerError::Io {
        path: path.display().to_string(),
        source,
    }
}

fn pb_split(s: Split) -> PbSplit {
    match s {
        Split::Train => PbSplit::Train,
        Split::Val => PbSplit::Val,
        Split::Test => PbSplit::Test,
    }
}

/// Builds the dataset for `spec` under `out`. Refuses an `out` that already holds a manifest.
pub fn build(spec: &GenSpec, cfg: &DatasetConfig, out: &Path) -> Result<Manifest> {
    spec.validate()?;
    cfg.split.validate()?;
    if out.join(MANIFEST_NAME).exists() {
        return Err(WorkerError::config(
            "out",
            format!("{} already holds a finished dataset", out.display()),
        ));
    }
    std::fs::create_dir_all(out).map_err(io(out))?;

    // Phase 1: physics labels for every scene.
    let sources = spec.scenes();
    let mut summary = Summary::default();
    let mut scenes: BTreeMap<SceneId, (Scene, Vec<ScenarioLabel>)> = BTreeMap::new();
    run_scenes(spec, &sources, cfg.threads, |o| -> Result<()> {
        summary.add(&o);
        if let SceneOutcome::Labelled {
            scene, scenarios, ..
        } = o
        {
            scenes.insert(scene.id, (scene, scenarios));
        }
        Ok(())
    })?;

    // Plan: scene-disjoint stratified splits.
    let classes: Vec<ScenarioClass> = scenes
        .values()
        .flat_map(|(_, ls)| {
            ls.iter().map(|l| ScenarioClass {
                scene: l.scene,
                target: l.target,
                stable: l.agnostic.stable,
            })
        })
        .collect();
    let split_plan = plan(spec.seed, &classes, &cfg.split)?;

    // Phase 2: render and write shards, each under a temporary name, renamed when finished.
    let renderer = Renderer::new(cfg.render.clone())?;
    let spec_json =
        serde_json::to_string(spec).map_err(|e| WorkerError::config("spec", e.to_string()))?;
    let mut splits = BTreeMap::new();
    for (i, split) in Split::ALL.iter().enumerate() {
        let dir = out.join(split.as_str());
        std::fs::create_dir_all(&dir).map_err(io(&dir))?;
        let kept = split_plan.kept.get(split).cloned().unwrap_or_default();
        let mut by_scene: BTreeMap<SceneId, Vec<u32>> = BTreeMap::new();
        for (scene, target) in kept {
            by_scene.entry(scene).or_default().push(target);
        }
        let mut shards = Vec::new();
        let mut writer: Option<(ShardWriter, PathBuf, PathBuf)> = None;
        let mut in_shard = 0usize;
        let finish =
            |w: (ShardWriter, PathBuf, PathBuf), shards: &mut Vec<ShardEntry>| -> Result<()> {
                let (w, tmp, dest) = w;
                let info = w.finish()?;
                std::fs::rename(&tmp, &dest).map_err(io(&dest))?;
                shards.push(ShardEntry {
                    path: dest
                        .strip_prefix(out)
                        .unwrap_or(&dest)
                        .display()
                        .to_string(),
                    bytes: info.bytes,
                    sha256: sha256_file(&dest)?,
                    scenarios: info.scenarios,
                    positives: info.positives,
                });
                Ok(())
            };
        // Scenes go into shards in a seeded random order (each scene's scenarios stay together,
        // sharing one render set-up): shards then mix scene types, so a reader's shuffle window
        // of a few shards already sees the whole distribution.
        let mut by_scene: Vec<(SceneId, Vec<u32>)> = by_scene.into_iter().collect();
        by_scene.sort_by_key(|(id, _)| {
            (
                crate::rng::Stream::from_words(&[spec.seed, id.0, 0x5a4d]).next_u64(),
                *id,
            )
        });
        for (scene_id, targets) in by_scene {
            let Some((scene, labels)) = scenes.get(&scene_id) else {
                continue;
            };
            let mut sr = renderer.scene(spec.seed, scene)?;
            for t in targets {
                let Some(label) = labels.iter().find(|l| l.target == t) else {
                    continue;
                };
                if writer.is_none() {
                    let name = format!("shard-{:05}.mcap", shards.len());
                    let dest = dir.join(&name);
                    let tmp = dir.join(format!(".{name}.tmp"));
                    let meta = BTreeMap::from([
                        ("job_spec".to_string(), spec_json.clone()),
                        (
                            "generator_version".to_string(),
                            crate::GENERATOR_VERSION.to_string(),
                        ),
                        (
                            "schema_version".to_string(),
                            farm_schemas::SCHEMA_VERSION.to_string(),
                        ),
                        ("split".to_string(), split.as_str().to_string()),
                    ]);
                    let w = ShardWriter::create(&tmp, meta)?;
                    writer = Some((w, tmp, dest));
                    in_shard = 0;
                }
                let images = sr.scenario(t);
                if let Some((w, ..)) = writer.as_mut() {
                    w.write(
                        label,
                        scene,
                        pb_split(*split),
                        spec.seed,
                        &sr.views,
                        &images,
                    )?;
                }
                in_shard += 1;
                let full = writer
                    .as_ref()
                    .is_some_and(|(w, ..)| w.bytes_on_disk() >= cfg.shard_target_bytes.max(1));
                if in_shard >= cfg.scenarios_per_shard.max(1) || full {
                    if let Some(w) = writer.take() {
                        finish(w, &mut shards)?;
                    }
                }
            }
        }
        if let Some(w) = writer.take() {
            finish(w, &mut shards)?;
        }
        let st = split_plan.stats[i];
        splits.insert(
            split.as_str().to_string(),
            SplitEntry {
                scenes: st.scenes,
                scenarios: shards.iter().map(|s| s.scenarios).sum(),
                positives: shards.iter().map(|s| s.positives).sum(),
                dropped_by_balance: st.dropped,
                shards,
            },
        );
    }
    let manifest = manifest::assemble(
        &spec_json,
        splits,
        &summary,
        split_plan.max_gap_pp,
        Vec::new(),
    );
    manifest.write_atomically(out)?;
    Ok(manifest)
}
