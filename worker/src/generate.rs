//! A dataset's phases that need physics or a renderer, shared by the single-process build
//! (`farm generate`) and the workers: label every scene ([`label_all`]), render and write one
//! shard ([`write_shard`]), and the whole build in one process ([`build`]). The plan between
//! them (split classes, shard tasks, names, manifest entries) is `farm_plan::shard_plan`.

use std::path::Path;

use farm_dataset::{sha256_file, Manifest, ShardEntry, MANIFEST_NAME};
use farm_plan::metadata::ShardMetadata;
use farm_plan::shard_plan::{
    pb_split, plan_dataset, split_entries, DatasetConfig, LabelledScenes, ShardTask,
};

use crate::error::{Result, WorkerError};
use crate::render::Renderer;
use crate::run::run_scenes;
use crate::shard::ShardWriter;
use farm_plan::spec::GenSpec;
use farm_plan::split::Split;
use farm_plan::summary::Summary;
use farm_plan::SceneOutcome;

fn io(path: &Path) -> impl Fn(std::io::Error) -> WorkerError + '_ {
    move |source| WorkerError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// Renders and writes one shard task to `path`, where it appears finished and synced (not yet
/// published: no manifest names it).
pub fn write_shard(
    spec: &GenSpec,
    renderer: &Renderer,
    task: &ShardTask,
    path: &Path,
) -> Result<crate::shard::ShardInfo> {
    let meta = ShardMetadata::new(spec, task.split).to_map()?;
    let mut w = ShardWriter::create(path, meta)?;
    for part in &task.scenes {
        if crate::failpoint::hit(crate::failpoint::Stage::Render, part.scene.id).is_some() {
            return Err(WorkerError::RenderBackend(format!(
                "failpoint: rendering scene {} failed",
                part.scene.id.0
            )));
        }
        let mut sr = renderer.scene(spec.seed, &part.scene)?;
        for label in &part.labels {
            let images = sr.scenario(label.target);
            w.write(
                label,
                &part.scene,
                pb_split(task.split),
                spec.seed,
                &sr.views,
                &images,
            )?;
        }
    }
    Ok(w.finish()?)
}

/// Labels every scene of `spec` on `threads` threads: the scenes and the statistics.
pub fn label_all(spec: &GenSpec, threads: usize) -> Result<(LabelledScenes, Summary)> {
    let sources = spec.scenes();
    let mut summary = Summary::default();
    let mut scenes = LabelledScenes::new();
    run_scenes(spec, &sources, threads, |o| -> Result<()> {
        summary.add_with(&o, &spec.label);
        if let SceneOutcome::Labelled {
            scene, scenarios, ..
        } = o
        {
            scenes.insert(scene.id, (scene, scenarios));
        }
        Ok(())
    })?;
    Ok((scenes, summary))
}

/// Builds the dataset for a resolved `spec` (`farm_plan::JobSpec::resolve` validated it)
/// under `out` in this process. Refuses an `out` that already holds a manifest.
pub fn build(spec: &GenSpec, cfg: &DatasetConfig, out: &Path) -> Result<Manifest> {
    if out.join(MANIFEST_NAME).exists() {
        return Err(WorkerError::config(
            "out",
            format!("{} already holds a finished dataset", out.display()),
        ));
    }
    std::fs::create_dir_all(out).map_err(io(out))?;
    let (scenes, summary) = label_all(spec, cfg.threads)?;
    let (split_plan, tasks) = plan_dataset(spec.seed, &scenes, cfg)?;
    let renderer = Renderer::new(cfg.render.clone())?;
    for split in Split::ALL {
        let dir = out.join(split.as_str());
        std::fs::create_dir_all(&dir).map_err(io(&dir))?;
    }
    let mut published = Vec::new();
    for task in &tasks {
        // The shard appears under its name only complete (AtomicFile), and the dataset only
        // once the manifest naming it is published.
        let dest = out.join(&task.path);
        let info = write_shard(spec, &renderer, task, &dest)?;
        let sha256 = sha256_file(&dest)?;
        published.push((
            task.split,
            ShardEntry {
                path: task.path.clone(),
                bytes: info.bytes,
                sha256,
                scenarios: info.scenarios,
                positives: info.positives,
            },
        ));
    }
    let splits = split_entries(&split_plan.stats, &published);
    let manifest =
        farm_plan::metadata::manifest(spec, splits, &summary, split_plan.max_gap_pp, Vec::new())?;
    manifest.write_atomically(out)?;
    Ok(manifest)
}
