//! Running the task documents a coordinator hands its workers (defined in
//! `farm_plan::task_doc`): a label task (a range of a job's scenes → label
//! records) and a shard task (a fixed scenario list → one shard under a temporary name). Both
//! are pure functions of the document, so any worker, any attempt, gives the same bytes.

use std::path::Path;

use farm_dataset::{Location, Store};

use farm_plan::shard_plan::ShardTask;
use farm_plan::spec::GenSpec;
use farm_plan::task_doc::{LabelResult, ShardResult};

use crate::error::{Result, WorkerError};
use crate::generate::write_shard;
use crate::render::Renderer;
use crate::run::run_scenes;

/// Labels a task's scenes on `threads` threads. The generation spec is a resolved one, checked
/// where it entered (`JobSpec::resolve`, or `farm_rpc::wire` on receipt).
pub fn run_label(
    generation: &GenSpec,
    first: u64,
    count: u64,
    threads: usize,
) -> Result<LabelResult> {
    crate::failpoint::delay_label(generation.seed, first, count);
    let all = generation.scenes();
    let lo = usize::try_from(first).unwrap_or(usize::MAX).min(all.len());
    let hi = usize::try_from(first.saturating_add(count))
        .unwrap_or(usize::MAX)
        .min(all.len());
    if lo >= hi || hi - lo != count as usize {
        return Err(WorkerError::config(
            "task.first",
            format!(
                "scenes {first}..{} are outside the job's {} scenes",
                first.saturating_add(count),
                all.len()
            ),
        ));
    }
    let mut outcomes = Vec::with_capacity(hi - lo);
    run_scenes(generation, &all[lo..hi], threads, |o| -> Result<()> {
        outcomes.push(o);
        Ok(())
    })?;
    Ok(LabelResult { outcomes })
}

/// Renders and writes a shard task to `tmp` (created parent directories, synced file). For an
/// object location the shard is written to the local temporary directory (`TMPDIR`) first, then
/// uploaded in one PUT and the local copy removed, whatever happened.
pub fn run_shard(
    generation: &GenSpec,
    renderer: &Renderer,
    tmp: &Location,
    task: &ShardTask,
) -> Result<ShardResult> {
    if let Some(path) = tmp.as_local() {
        return write_local(generation, renderer, path, task);
    }
    let (dir, name) = tmp.split_last().ok_or_else(|| {
        WorkerError::config(
            "task.tmp",
            format!("{tmp}: expected an object under a prefix"),
        )
    })?;
    let staged = std::env::temp_dir().join(format!(
        "farm-{}-{}",
        std::process::id(),
        name.trim_start_matches('.')
    ));
    let result = write_local(generation, renderer, &staged, task).and_then(|r| {
        Store::open(&dir)?.upload(&staged, &name)?;
        Ok(r)
    });
    let _ = std::fs::remove_file(&staged);
    result
}

/// Removes an abandoned attempt's temporary (a file, or an object); one never written is fine.
pub fn discard(tmp: &Location) {
    match tmp.as_local() {
        Some(path) => {
            let _ = std::fs::remove_file(path);
        }
        None => {
            if let Some((dir, name)) = tmp.split_last() {
                let _ = Store::open(&dir).and_then(|s| s.delete(&name));
            }
        }
    }
}

fn write_local(
    generation: &GenSpec,
    renderer: &Renderer,
    tmp: &Path,
    task: &ShardTask,
) -> Result<ShardResult> {
    if let Some(dir) = tmp.parent() {
        std::fs::create_dir_all(dir).map_err(|source| WorkerError::Io {
            path: dir.display().to_string(),
            source,
        })?;
    }
    let info = write_shard(generation, renderer, task, tmp)?;
    Ok(ShardResult {
        bytes: info.bytes,
        sha256: farm_dataset::sha256_file(tmp)?,
        scenarios: info.scenarios,
        positives: info.positives,
    })
}
