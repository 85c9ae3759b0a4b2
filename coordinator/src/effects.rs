//! What the job state machine asks the outside world to do, as values: publish a shard, write
//! a job's final files. The state machine returns them under the state lock; [`run`] carries
//! them out with no lock held (on a blocking pool, see `server::Executor`), and the result goes
//! back to `Coordinator::apply` as an event — where the lease is checked again. A slow store
//! thus stalls one task's publication, never a heartbeat.

use std::collections::BTreeMap;
use std::path::PathBuf;

use farm_dataset::{DatasetError, Manifest, ShardEntry, SplitEntry, Store, MANIFEST_NAME};
use farm_plan::task_doc::LabelResult;
use farm_plan::{GenSpec, SceneOutcome, Summary};

use crate::states::StoredTaskState;

use crate::confined::Confined;
use crate::error::{CoordError, Result};
use crate::ids::{JobId, LeaseId, TaskId, WorkerId};

/// An effect.
#[derive(Debug, Clone)]
pub enum Effect {
    /// Check an attempt's temporary shard against the worker's report (size, SHA-256 from
    /// one read) and move it to its final name, durably.
    PublishShard(PublishShard),
    /// A settled job's final files: labels (physics-only jobs), temporaries of abandoned
    /// attempts removed, the manifest last.
    Finalize(Finalize),
}

/// See [`Effect::PublishShard`].
#[derive(Debug, Clone)]
pub struct PublishShard {
    /// The job.
    pub job: JobId,
    /// The task.
    pub task: TaskId,
    /// The attempt's lease.
    pub lease: LeaseId,
    /// Its holder.
    pub worker: WorkerId,
    /// The job's output.
    pub store: Store,
    /// The same output reached from its allowed root without following links (local outputs).
    pub confined: Option<Confined>,
    /// The attempt's temporary file.
    pub tmp: String,
    /// What the manifest will list if the file checks out (path, bytes, sha256, counts as
    /// the worker reported them).
    pub expect: ShardEntry,
}

/// See [`Effect::Finalize`].
#[derive(Debug, Clone)]
pub struct Finalize {
    /// The job.
    pub job: JobId,
    /// The job's output.
    pub store: Store,
    /// The same output reached from its allowed root without following links (local outputs).
    pub confined: Option<Confined>,
    /// Folders whose `.*.tmp` files are removed.
    pub temp_dirs: Vec<String>,
    /// What the manifest is made of, written last.
    pub plan: Box<ManifestPlan>,
}

/// A manifest but for its label summary, which is read from the committed label results here,
/// outside the lock (at 1e7 scenes that read is gigabytes: docs/benchmarks.md, "Coordinator
/// memory").
#[derive(Debug, Clone)]
pub struct ManifestPlan {
    /// The job's generation spec.
    pub generation: GenSpec,
    /// Per split: counts and the published shards.
    pub splits: BTreeMap<String, SplitEntry>,
    /// The split plan's worst stable-fraction gap (pp).
    pub max_gap_pp: f64,
    /// The quarantined tasks, described.
    pub quarantined: Vec<String>,
    /// The state database (`coordinator.sqlite`) the label results are read from.
    pub state: PathBuf,
    /// The job's row there.
    pub job_row: u64,
    /// Its label tasks are `1..=label_tasks`.
    pub label_tasks: u64,
    /// A physics-only job: `labels.jsonl` is written too.
    pub labels_only: bool,
}

/// What an effect did.
#[derive(Debug)]
pub enum Done {
    /// A shard publication: the entry, or why the file did not check out.
    Published {
        /// The effect.
        effect: Box<PublishShard>,
        /// Its outcome.
        outcome: Result<ShardEntry>,
    },
    /// A job's final files: the manifest written, or why not.
    Finalized {
        /// The job.
        job: JobId,
        /// Its outcome.
        outcome: Result<Box<Manifest>>,
    },
}

/// Carries out an effect. Blocking: call it with no lock held.
pub fn run(effect: Effect) -> Done {
    match effect {
        Effect::PublishShard(p) => {
            let outcome = publish(&p);
            Done::Published {
                effect: Box::new(p),
                outcome,
            }
        }
        Effect::Finalize(f) => {
            let outcome = finalize(&f);
            Done::Finalized {
                job: f.job,
                outcome,
            }
        }
    }
}

fn publish(p: &PublishShard) -> Result<ShardEntry> {
    let shown = p.store.shown(&p.tmp);
    let bad = |m: String| CoordError::request("result", format!("{shown}: {m}"));
    crate::failpoint::before_publish();
    // One read measures size and hash (on object storage one GET); a failed read is an error
    // of the store, reported as such — never retried here with a second download.
    let digest = match &p.confined {
        Some(c) => c.digest(&p.tmp)?,
        None => p.store.digest(&p.tmp)?,
    };
    let (bytes, sha) = digest.ok_or_else(|| bad("not found".into()))?;
    if bytes != p.expect.bytes {
        return Err(bad(format!(
            "{bytes} bytes stored, the worker reports {}",
            p.expect.bytes
        )));
    }
    // On object storage the digest read the object back: the published bytes are the checked
    // ones, whatever happened to the upload.
    if sha != p.expect.sha256 {
        return Err(bad(format!(
            "sha256 {sha}, the worker reports {}",
            p.expect.sha256
        )));
    }
    // Local: the file is synced before the rename and its folder after, so the name the
    // commit records survives a power cut (see `Store::rename`).
    crate::failpoint::in_publish();
    match &p.confined {
        Some(c) => c.rename(&p.tmp, &p.expect.path)?,
        None => p.store.rename(&p.tmp, &p.expect.path)?,
    }
    Ok(p.expect.clone())
}

/// The summary of every committed scene, and for a physics-only job its labels as JSON lines,
/// from the label results read one at a time in task order (the order `farm generate` adds
/// them in, so the summary's sums match to the bit).
fn summarize(p: &ManifestPlan) -> Result<(Summary, Option<Vec<u8>>)> {
    let db = crate::state_db::Store::open_reader(&p.state)?;
    let mut summary = Summary::default();
    let mut labels = p.labels_only.then(Vec::new);
    db.each_task(p.job_row, &mut |row| {
        let label = (1..=p.label_tasks).contains(&row.task);
        if !label || row.state != StoredTaskState::Done {
            return Ok(());
        }
        let r: LabelResult = serde_json::from_slice(&row.result)
            .map_err(|e| CoordError::request("result", format!("label task {}: {e}", row.task)))?;
        for o in &r.outcomes {
            summary.add_with(o, &p.generation.label);
            if let (Some(out), SceneOutcome::Labelled { scenarios, .. }) = (&mut labels, o) {
                for l in scenarios {
                    serde_json::to_writer(&mut *out, l)
                        .map_err(|e| CoordError::request("labels", e.to_string()))?;
                    out.push(b'\n');
                }
            }
        }
        Ok(())
    })?;
    Ok((summary, labels))
}

fn finalize(f: &Finalize) -> Result<Box<Manifest>> {
    let p = &f.plan;
    let (summary, labels) = summarize(p)?;
    let manifest = farm_plan::metadata::manifest(
        &p.generation,
        p.splits.clone(),
        &summary,
        p.max_gap_pp,
        p.quarantined.clone(),
    )?;
    let out = Output {
        store: &f.store,
        confined: f.confined.as_ref(),
    };
    if let Some(labels) = &labels {
        out.write("labels.jsonl", labels)?;
    }
    // Temporary files of abandoned attempts (killed or partitioned workers) go before the
    // dataset is declared finished; none was ever visible under a final name.
    for dir in &f.temp_dirs {
        for name in out.list(dir)? {
            if name.starts_with('.') && name.ends_with(".tmp") {
                out.delete(&format!("{dir}/{name}"))?;
            }
        }
    }
    let bytes = manifest.to_bytes(&f.store.shown(MANIFEST_NAME))?;
    out.write(MANIFEST_NAME, &bytes)?;
    Ok(Box::new(manifest))
}

/// A job's output: confined when local, the store otherwise.
struct Output<'a> {
    store: &'a Store,
    confined: Option<&'a Confined>,
}

impl Output<'_> {
    fn write(&self, rel: &str, bytes: &[u8]) -> Result<()> {
        match self.confined {
            Some(c) => c.write(rel, bytes),
            None => Ok(self.store.write(rel, bytes.to_vec())?),
        }
    }

    fn list(&self, dir: &str) -> Result<Vec<String>> {
        if let Some(c) = self.confined {
            return c.list(dir);
        }
        match self.store.list(dir) {
            Ok(n) => Ok(n),
            Err(DatasetError::Io { cause, .. }) if cause.kind() == std::io::ErrorKind::NotFound => {
                Ok(Vec::new())
            }
            Err(e) => Err(e.into()),
        }
    }

    fn delete(&self, rel: &str) -> Result<()> {
        match self.confined {
            Some(c) => c.delete(rel),
            None => Ok(self.store.delete(rel)?),
        }
    }
}

/// True when an error is the store's (unreachable, slow, full), not the attempt's: such a
/// failure is retried without counting toward quarantine.
pub fn is_environmental(e: &CoordError) -> bool {
    match e {
        CoordError::Dataset(DatasetError::Remote { .. }) => true,
        CoordError::Dataset(DatasetError::Io { cause, .. }) => {
            farm_dataset::io_is_environmental(cause)
        }
        _ => false,
    }
}
