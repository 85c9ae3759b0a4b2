//! One job's life (design §1) as plain code: phase 1 label tasks over scene ranges; once every
//! one is settled, the split plan and the shard tasks (fixed scenario lists); once those are
//! settled, `manifest.json`. Results are validated and shards published here (rename from the
//! attempt's temporary name) before the task is committed. A job is rebuilt after a restart
//! from its spec and its committed task rows alone: planning is deterministic.

use std::collections::BTreeMap;

use farm_dataset::{Manifest, ShardEntry, Store};
use farm_worker::dataset::{self as ds, manifest::assemble, LabelledScenes, ShardTask};
use farm_worker::split::{plan, Split, SplitPlan};
use farm_worker::task_doc::{LabelResult, ShardResult, TaskDoc};
use farm_worker::{SceneOutcome, Summary};

use crate::error::{CoordError, Result};
use crate::spec::JobSpec;
use crate::store::TaskRow;
use crate::tasks::{LeaseId, TaskId, TaskState, TaskTable};

/// Where a job stands.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum JobState {
    /// Phase 1.
    Labelling,
    /// Phase 2.
    Rendering,
    /// Manifest written.
    Finished,
    /// Gave up (names why).
    Failed(String),
    /// Stopped by an operator.
    Cancelled,
}

impl JobState {
    /// Lower-case name.
    pub fn name(&self) -> &'static str {
        match self {
            JobState::Labelling => "labelling",
            JobState::Rendering => "rendering",
            JobState::Finished => "finished",
            JobState::Failed(_) => "failed",
            JobState::Cancelled => "cancelled",
        }
    }

    /// True when no more work will happen.
    pub fn is_terminal(&self) -> bool {
        matches!(
            self,
            JobState::Finished | JobState::Failed(_) | JobState::Cancelled
        )
    }
}

/// What a task is.
#[derive(Debug, Clone)]
enum Work {
    Label { first: u64, count: u64 },
    Shard(Box<ShardTask>),
}

/// Progress of one phase.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PhaseView {
    /// `label` or `shard`.
    pub name: String,
    /// Tasks.
    pub total: u64,
    /// Committed.
    pub done: u64,
    /// Leased now.
    pub running: u64,
    /// Given up.
    pub quarantined: u64,
    /// Seconds since the phase started (to its end once over).
    pub elapsed_s: f64,
}

/// A job.
#[derive(Debug)]
pub struct Job {
    /// Its id.
    pub id: u64,
    /// The validated spec.
    pub spec: JobSpec,
    /// Its output, opened (a directory or an object-store prefix).
    store: Store,
    /// The finished job's summary, read from its manifest once (on object storage every
    /// `farm status` poll would otherwise be a GET).
    summary: std::sync::OnceLock<String>,
    /// Lease table over both phases' tasks.
    pub table: TaskTable,
    /// Where it stands.
    pub state: JobState,
    work: BTreeMap<TaskId, Work>,
    outcomes: BTreeMap<TaskId, Vec<SceneOutcome>>,
    published: BTreeMap<TaskId, ShardEntry>,
    split_plan: Option<SplitPlan>,
    first_shard_task: u64,
    phase_ms: [(Option<u64>, Option<u64>); 2],
}

/// Size and SHA-256 of an attempt's temporary shard, computed by the caller outside the
/// coordinator's lock (on object storage that is a GET of the whole shard).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ShardDigest {
    /// Bytes stored.
    pub bytes: u64,
    /// Hex SHA-256 of them.
    pub sha256: String,
}

impl ShardDigest {
    /// Measures `rel` in `store`; `None` when it is not there (the check under the lock then
    /// reports it).
    pub fn of(store: &Store, rel: &str) -> Result<Option<Self>> {
        Ok(store
            .digest(rel)?
            .map(|(bytes, sha256)| ShardDigest { bytes, sha256 }))
    }
}

/// First task id of phase 2 is above every phase-1 id.
const SHARD_TASK_BASE: u64 = 1 << 32;

impl Job {
    /// A new job, or one rebuilt from its committed task rows.
    pub fn new(
        id: u64,
        spec: JobSpec,
        generation: u64,
        rows: &[TaskRow],
        now_ms: u64,
    ) -> Result<Self> {
        let lease_ms = (spec.tasks.lease_s * 1000.0) as u64;
        let store = Store::open(&spec.out)?;
        let mut job = Job {
            store,
            summary: std::sync::OnceLock::new(),
            id,
            table: TaskTable::new(generation, lease_ms, spec.tasks.max_failures),
            state: JobState::Labelling,
            work: BTreeMap::new(),
            outcomes: BTreeMap::new(),
            published: BTreeMap::new(),
            split_plan: None,
            first_shard_task: SHARD_TASK_BASE,
            phase_ms: [(Some(now_ms), None), (None, None)],
            spec,
        };
        let n = job.spec.generation.scenes().len() as u64;
        let per = u64::from(job.spec.tasks.scenes_per_task);
        let mut first = 0;
        let mut t = 1;
        while first < n {
            let count = per.min(n - first);
            job.work.insert(TaskId(t), Work::Label { first, count });
            first += count;
            t += 1;
        }
        let rows: BTreeMap<u64, &TaskRow> = rows.iter().map(|r| (r.task, r)).collect();
        let ids: Vec<TaskId> = job.work.keys().copied().collect();
        for id in ids {
            job.restore(id, rows.get(&id.0).copied())?;
        }
        job.advance(now_ms)?;
        if job.state == JobState::Rendering {
            let ids: Vec<TaskId> = job
                .work
                .keys()
                .filter(|t| t.0 >= SHARD_TASK_BASE)
                .copied()
                .collect();
            for id in ids {
                job.restore(id, rows.get(&id.0).copied())?;
            }
            job.advance(now_ms)?;
        }
        Ok(job)
    }

    /// Puts a task in the table in its recorded state (pending when none).
    fn restore(&mut self, id: TaskId, row: Option<&TaskRow>) -> Result<()> {
        let Some(row) = row else {
            self.table.insert(id, TaskState::Pending, 0);
            return Ok(());
        };
        match row.state.as_str() {
            "done" => {
                self.apply_result(id, &row.result, false)?;
                self.table.insert(id, TaskState::Done, row.failures);
            }
            "quarantined" => self.table.insert(
                id,
                TaskState::Quarantined {
                    error: row.error.clone(),
                },
                row.failures,
            ),
            _ => self.table.insert(id, TaskState::Pending, row.failures),
        }
        Ok(())
    }

    /// The JSON document of a task.
    pub fn payload(&self, id: TaskId, attempt: LeaseId) -> Result<(bool, Vec<u8>)> {
        let work = self
            .work
            .get(&id)
            .ok_or_else(|| CoordError::request("task_id", format!("unknown task {}", id.0)))?;
        let doc = match work {
            Work::Label { first, count } => TaskDoc::Label {
                generation: self.spec.generation.clone(),
                first: *first,
                count: *count,
            },
            Work::Shard(task) => TaskDoc::Shard {
                generation: self.spec.generation.clone(),
                render: self.spec.render.clone(),
                tmp: self.spec.out.join(&self.temp_rel(task, attempt)),
                task: (**task).clone(),
            },
        };
        let is_label = matches!(work, Work::Label { .. });
        let bytes =
            serde_json::to_vec(&doc).map_err(|e| CoordError::request("payload", e.to_string()))?;
        Ok((is_label, bytes))
    }

    /// Unique to (task, attempt): a retried or duplicated task never writes over another's file.
    fn temp_rel(&self, task: &ShardTask, attempt: LeaseId) -> String {
        ds::temp_rel(&task.path, &format!("a{:x}", attempt.0))
    }

    /// Validates a result and, for a shard, publishes it; `live` false when replaying a
    /// committed row (nothing to publish). Returns nothing; the caller commits.
    fn apply_result(&mut self, id: TaskId, result: &[u8], live: bool) -> Result<()> {
        let bad = |m: String| CoordError::request("result", m);
        match self.work.get(&id) {
            Some(Work::Label { first, count }) => {
                let r: LabelResult = serde_json::from_slice(result)
                    .map_err(|e| bad(format!("not a label result: {e}")))?;
                let want: Vec<u64> = (*first..first + count).collect();
                let got: Vec<u64> = r.outcomes.iter().map(|o| o.id().0).collect();
                if got != want {
                    return Err(bad(format!(
                        "label result covers scenes {:?}, the task is {first}..{}",
                        got.first()..got.last(),
                        first + count
                    )));
                }
                self.outcomes.insert(id, r.outcomes);
            }
            Some(Work::Shard(task)) => {
                let entry = if live {
                    return Err(bad("shard results go through publish_shard".into()));
                } else {
                    let e: ShardEntry = serde_json::from_slice(result)
                        .map_err(|e| bad(format!("not a shard entry: {e}")))?;
                    if e.path != task.path {
                        return Err(bad(format!(
                            "recorded shard {} is not {}",
                            e.path, task.path
                        )));
                    }
                    e
                };
                self.published.insert(id, entry);
            }
            None => return Err(bad(format!("unknown task {}", id.0))),
        }
        Ok(())
    }

    /// Where an attempt of a shard task leaves its file (for [`ShardDigest::of`]); `None` for
    /// label tasks.
    pub fn shard_temp(&self, id: TaskId, lease: LeaseId) -> Option<(Store, String)> {
        match self.work.get(&id) {
            Some(Work::Shard(task)) => Some((self.store.clone(), self.temp_rel(task, lease))),
            _ => None,
        }
    }

    /// Validates a completion's result document and returns the row to commit. A shard is
    /// checked (size, SHA-256 — `digest` when the caller measured it already — counts) and
    /// renamed from its temporary name to its final one.
    pub fn accept(
        &mut self,
        id: TaskId,
        lease: LeaseId,
        result: &[u8],
        digest: Option<ShardDigest>,
    ) -> Result<TaskRow> {
        let failures = self.table.get(id).map_or(0, |t| t.failures);
        let stored = match self.work.get(&id) {
            Some(Work::Shard(task)) => {
                let task = (**task).clone();
                let r: ShardResult = serde_json::from_slice(result).map_err(|e| {
                    CoordError::request("result", format!("not a shard result: {e}"))
                })?;
                let entry = self.publish_shard(&task, lease, &r, digest)?;
                let bytes = serde_json::to_vec(&entry)
                    .map_err(|e| CoordError::request("result", e.to_string()))?;
                self.published.insert(id, entry);
                bytes
            }
            _ => {
                self.apply_result(id, result, true)?;
                result.to_vec()
            }
        };
        Ok(TaskRow {
            task: id.0,
            state: "done".into(),
            failures,
            result: stored,
            error: String::new(),
        })
    }

    fn publish_shard(
        &self,
        task: &ShardTask,
        lease: LeaseId,
        r: &ShardResult,
        digest: Option<ShardDigest>,
    ) -> Result<ShardEntry> {
        let tmp = self.temp_rel(task, lease);
        let bad =
            |m: String| CoordError::request("result", format!("{}: {m}", self.store.shown(&tmp)));
        let digest = match digest {
            Some(d) => d,
            None => ShardDigest::of(&self.store, &tmp)?.ok_or_else(|| bad("not found".into()))?,
        };
        let size = digest.bytes;
        if size != r.bytes {
            return Err(bad(format!(
                "{size} bytes stored, the worker reports {}",
                r.bytes
            )));
        }
        // On object storage the digest read the object back: the published bytes are the
        // checked ones, whatever happened to the upload.
        let sha = digest.sha256;
        if sha != r.sha256 {
            return Err(bad(format!(
                "sha256 {sha}, the worker reports {}",
                r.sha256
            )));
        }
        if r.scenarios != task.scenarios() as u64 {
            return Err(bad(format!(
                "{} scenarios, the task lists {}",
                r.scenarios,
                task.scenarios()
            )));
        }
        self.store.rename(&tmp, &task.path)?;
        Ok(ShardEntry {
            path: task.path.clone(),
            bytes: r.bytes,
            sha256: sha,
            scenarios: r.scenarios,
            positives: r.positives,
        })
    }

    /// Moves to the next phase when the current one is settled; writes the manifest at the end.
    pub fn advance(&mut self, now_ms: u64) -> Result<()> {
        if self.state == JobState::Labelling && self.phase_settled(false) {
            self.phase_ms[0].1 = Some(now_ms);
            self.plan_shards()?;
            self.state = JobState::Rendering;
            self.phase_ms[1].0 = Some(now_ms);
        }
        if self.state == JobState::Rendering && self.phase_settled(true) {
            self.phase_ms[1].1 = Some(now_ms);
            self.write_manifest()?;
            self.state = JobState::Finished;
        }
        Ok(())
    }

    fn phase_settled(&self, shards: bool) -> bool {
        let range = if shards {
            SHARD_TASK_BASE..u64::MAX
        } else {
            0..SHARD_TASK_BASE
        };
        !self.table.any_open(range)
    }

    fn labelled(&self) -> (LabelledScenes, Summary) {
        let mut scenes = LabelledScenes::new();
        let mut summary = Summary::default();
        for outcomes in self.outcomes.values() {
            for o in outcomes {
                summary.add(o);
                if let SceneOutcome::Labelled {
                    scene, scenarios, ..
                } = o
                {
                    scenes.insert(scene.id, (scene.clone(), scenarios.clone()));
                }
            }
        }
        (scenes, summary)
    }

    fn plan_shards(&mut self) -> Result<()> {
        let (scenes, _) = self.labelled();
        let seed = self.spec.generation.seed;
        let split_plan = plan(seed, &ds::classes(&scenes), &self.spec.split)?;
        if self.spec.labels_only {
            self.write_labels(&scenes)?;
            self.split_plan = Some(split_plan);
            return Ok(());
        }
        let tasks = ds::plan_shards(seed, &scenes, &split_plan, &self.spec.dataset_config());
        // Object stores have no folders; a local output gets its split folders for the workers.
        if let Some(out) = self.spec.out.as_local() {
            for split in Split::ALL {
                let dir = out.join(split.as_str());
                std::fs::create_dir_all(&dir).map_err(CoordError::io(&dir))?;
            }
        }
        for (i, t) in tasks.into_iter().enumerate() {
            let id = TaskId(self.first_shard_task + i as u64);
            self.work.insert(id, Work::Shard(Box::new(t)));
            if self.table.get(id).is_none() {
                self.table.insert(id, TaskState::Pending, 0);
            }
        }
        self.split_plan = Some(split_plan);
        Ok(())
    }

    /// A physics-only job's output: one label record per line, in scene order, published by
    /// rename.
    fn write_labels(&self, scenes: &LabelledScenes) -> Result<()> {
        let mut out = Vec::new();
        for (_, labels) in scenes.values() {
            for l in labels {
                serde_json::to_writer(&mut out, l)
                    .map_err(|e| CoordError::request("labels", e.to_string()))?;
                out.push(b'\n');
            }
        }
        Ok(self.store.write("labels.jsonl", out)?)
    }

    fn quarantined(&self) -> Vec<String> {
        self.table
            .tasks()
            .filter_map(|t| match &t.state {
                TaskState::Quarantined { error } => Some(match self.work.get(&t.id) {
                    Some(Work::Label { first, count }) => format!(
                        "label task {} (scenes {first}..{}): {error}",
                        t.id.0,
                        first + count
                    ),
                    Some(Work::Shard(s)) => format!("shard task {} ({}): {error}", t.id.0, s.path),
                    None => format!("task {}: {error}", t.id.0),
                }),
                _ => None,
            })
            .collect()
    }

    fn write_manifest(&self) -> Result<()> {
        let Some(split_plan) = &self.split_plan else {
            return Ok(());
        };
        let (_, summary) = self.labelled();
        let mut shards: Vec<(Split, ShardEntry)> = Vec::new();
        for (id, e) in &self.published {
            if let Some(Work::Shard(t)) = self.work.get(id) {
                shards.push((t.split, e.clone()));
            }
        }
        let splits = ds::split_entries(split_plan, &shards);
        let spec_json = ds::spec_json(&self.spec.generation)?;
        let m = assemble(
            &spec_json,
            splits,
            &summary,
            split_plan.max_gap_pp,
            self.quarantined(),
        );
        // Temporary files of abandoned attempts (killed or partitioned workers) go before the
        // dataset is declared finished; none was ever visible under a final name.
        for split in Split::ALL {
            for name in self.store.list(split.as_str()).unwrap_or_default() {
                if name.starts_with('.') && name.ends_with(".tmp") {
                    let _ = self.store.delete(&format!("{}/{name}", split.as_str()));
                }
            }
        }
        m.publish(&self.store)?;
        Ok(())
    }

    /// Progress per phase.
    pub fn phases(&self, now_ms: u64) -> Vec<PhaseView> {
        let mut out = Vec::new();
        for (k, name) in ["label", "shard"].iter().enumerate() {
            let mut v = PhaseView {
                name: (*name).into(),
                ..PhaseView::default()
            };
            for t in self
                .table
                .tasks()
                .filter(|t| (t.id.0 >= SHARD_TASK_BASE) == (k == 1))
            {
                v.total += 1;
                match t.state {
                    TaskState::Done => v.done += 1,
                    TaskState::Leased { .. } => v.running += 1,
                    TaskState::Quarantined { .. } => v.quarantined += 1,
                    TaskState::Pending => {}
                }
            }
            if let (Some(a), b) = self.phase_ms[k] {
                v.elapsed_s = (b.unwrap_or(now_ms).saturating_sub(a)) as f64 / 1000.0;
            }
            out.push(v);
        }
        out
    }

    /// Per-split counts for the final summary (JSON).
    pub fn summary_json(&self) -> String {
        if self.state != JobState::Finished {
            return String::new();
        }
        if let Some(s) = self.summary.get() {
            return s.clone();
        }
        let text = Manifest::read_from(&self.store).ok().and_then(|m| {
            let splits: BTreeMap<&String, serde_json::Value> = m
                .splits
                .iter()
                .map(|(k, s)| {
                    (
                        k,
                        serde_json::json!({"scenes": s.scenes, "scenarios": s.scenarios,
                                "positives": s.positives, "shards": s.shards.len(),
                                "bytes": s.shards.iter().map(|x| x.bytes).sum::<u64>()}),
                    )
                })
                .collect();
            serde_json::to_string(&serde_json::json!({
                "splits": splits,
                "total_scenarios": m.total_scenarios,
                "total_positives": m.total_positives,
                "quarantined": m.quarantined,
                "labelling": m.labelling,
            }))
            .ok()
        });
        // Only a successful read is kept: a store hiccup is retried at the next poll.
        match text {
            Some(t) => self.summary.get_or_init(|| t).clone(),
            None => String::new(),
        }
    }

    /// A quarantine row to commit.
    pub fn quarantine_row(&self, id: TaskId) -> Option<TaskRow> {
        let t = self.table.get(id)?;
        let (state, error) = match &t.state {
            TaskState::Quarantined { error } => ("quarantined", error.clone()),
            _ => ("pending", t.last_error.clone().unwrap_or_default()),
        };
        Some(TaskRow {
            task: id.0,
            state: state.into(),
            failures: t.failures,
            result: Vec::new(),
            error,
        })
    }
}
