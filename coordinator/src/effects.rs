//! What the job state machine asks the outside world to do, as values: publish a shard, write
//! a job's final files. The state machine returns them under the state lock; [`run`] carries
//! them out with no lock held (on a blocking pool, see `server::Executor`), and the result goes
//! back to `Coordinator::apply` as an event — where the lease is checked again. A slow store
//! thus stalls one task's publication, never a heartbeat.

use farm_dataset::{DatasetError, Manifest, ShardEntry, Store, MANIFEST_NAME};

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
    /// `labels.jsonl` of a physics-only job.
    pub labels: Option<Vec<u8>>,
    /// Folders whose `.*.tmp` files are removed.
    pub temp_dirs: Vec<String>,
    /// Written last.
    pub manifest: Box<Manifest>,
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
    /// A job's final files.
    Finalized {
        /// The job.
        job: JobId,
        /// The manifest written.
        manifest: Box<Manifest>,
        /// Its outcome.
        outcome: Result<()>,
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
                manifest: f.manifest,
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

fn finalize(f: &Finalize) -> Result<()> {
    let out = Output {
        store: &f.store,
        confined: f.confined.as_ref(),
    };
    if let Some(labels) = &f.labels {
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
    let bytes = f.manifest.to_bytes(&f.store.shown(MANIFEST_NAME))?;
    out.write(MANIFEST_NAME, &bytes)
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
