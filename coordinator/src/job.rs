//! One job's life (design §1) as plain code: phase 1 label tasks over scene ranges; once every
//! one is settled, the split plan and the shard tasks (fixed scenario lists); once those are
//! settled, `manifest.json`. Results are validated here; what needs the store (publishing a
//! shard, the final files) leaves as an [`Effect`] and comes back as an event, so nothing here
//! blocks on I/O. A job is rebuilt after a restart from its spec and its committed task rows
//! alone: planning is deterministic.

use crate::states::StoredTaskState;
use farm_rpc::view::{JobStateName, PhaseView, SplitSummary};
use std::collections::BTreeMap;

use farm_dataset::{Manifest, ShardEntry, Store};
use farm_plan::shard_plan::{self as ds, LabelledScenes, ShardTask};
use farm_plan::split::{plan, Split, SplitPlan};
use farm_plan::task_doc::{LabelResult, ShardResult, TaskDoc, TaskResult};
use farm_plan::{SceneOutcome, Summary};

use crate::confined::Confined;
use crate::effects::{Effect, Finalize, PublishShard};
use crate::error::{CoordError, Result};
use crate::ids::{JobId, WorkerId};
use crate::state_db::TaskRow;
use crate::tasks::{LeaseId, TaskId, TaskState, TaskTable};
use farm_plan::ResolvedSpec;

mod phases;

/// Where a job stands.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum JobState {
    /// Phase 1.
    Labelling,
    /// Phase 2.
    Rendering,
    /// Every task settled; the final files are being written (or will be retried).
    Publishing,
    /// Manifest written, every task done.
    Finished,
    /// Manifest written without the quarantined tasks' data.
    Incomplete,
    /// Gave up (names why).
    Failed(String),
    /// Stopped by an operator.
    Cancelled,
}

impl JobState {
    /// Which state, without its data.
    pub fn kind(&self) -> JobStateName {
        match self {
            JobState::Labelling => JobStateName::Labelling,
            JobState::Rendering => JobStateName::Rendering,
            JobState::Publishing => JobStateName::Publishing,
            JobState::Finished => JobStateName::Finished,
            JobState::Incomplete => JobStateName::Incomplete,
            JobState::Failed(_) => JobStateName::Failed,
            JobState::Cancelled => JobStateName::Cancelled,
        }
    }

    /// Lower-case name.
    pub fn name(&self) -> &'static str {
        self.kind().as_str()
    }

    /// True when no more work will happen.
    pub fn is_terminal(&self) -> bool {
        self.kind().is_terminal()
    }
}

/// Final-file attempts after which a job is failed (each retried after [`FINALIZE_BACKOFF_MS`]).
const MAX_FINALIZE_ATTEMPTS: u32 = 10;
/// Pause before the final files are tried again after a store failure.
const FINALIZE_BACKOFF_MS: u64 = 2_000;

/// What a task is: a label task's range follows from its id (ids are dense), so a million
/// label tasks hold no per-task work in memory.
#[derive(Debug, Clone, Copy)]
enum Work<'a> {
    Label { first: u64, count: u64 },
    Shard(&'a ShardTask),
}

/// A job.
#[derive(Debug)]
pub struct Job {
    /// Its id (0 until the state store assigns one).
    pub id: JobId,
    /// The validated spec.
    pub spec: ResolvedSpec,
    /// Share of leases against other running jobs (1..=100).
    pub priority: u32,
    /// The fair-share scheduler's pass (see `core::Coordinator::lease`).
    pub pass: u64,
    /// Its output, opened (a directory or an object-store prefix).
    store: Store,
    /// A local output as the coordinator writes it: from its allowed root, no links followed
    /// (set by the coordinator once the job is admitted; see [`Job::confine`]).
    confined: Option<Confined>,
    /// The finished job's per-split summary, made from the manifest it wrote.
    summary: Vec<SplitSummary>,
    /// The final files: in flight, or when they may be tried again, and attempts so far.
    finalize_in_flight: bool,
    finalize_retry_at: u64,
    finalize_attempts: u32,
    /// Lease table over both phases' tasks.
    pub table: TaskTable,
    /// Where it stands.
    pub state: JobState,
    /// Phase 1 has tasks `1..=label_tasks`, each of `scenes_per_task` scenes (the last fewer).
    label_tasks: u64,
    shards: BTreeMap<TaskId, ShardTask>,
    outcomes: BTreeMap<TaskId, Vec<SceneOutcome>>,
    published: BTreeMap<TaskId, ShardEntry>,
    split_plan: Option<SplitPlan>,
    first_shard_task: u64,
    phase_ms: [(Option<u64>, Option<u64>); 2],
}

/// First task id of phase 2 is above every phase-1 id.
const SHARD_TASK_BASE: u64 = 1 << 32;

/// Coordinator memory one scene of a running job may hold: its label results are kept until
/// phase 2 is planned and copied into the shard tasks (a demo scene's results, twice for the
/// copy, rounded up; what they measure: docs/benchmarks.md, "Coordinator memory").
pub const BYTES_PER_SCENE: u64 = 4096;
/// Per task: a slot in the lease table, rounded up (docs/benchmarks.md, "Coordinator memory").
pub const BYTES_PER_TASK: u64 = 8;

impl Job {
    /// A new job, or one rebuilt from its committed task rows; the id is set by the caller.
    /// Only memory: the spec's size was bounded at admission, and nothing here touches the
    /// output.
    pub fn build(spec: ResolvedSpec, priority: u32, rows: &[TaskRow], now_ms: u64) -> Result<Self> {
        // Bounded at parse time (tasks.lease_s ≤ one day), so this cannot overflow.
        let lease_ms = (spec.tasks.lease_s * 1000.0) as u64;
        let store = Store::open(&spec.out)?;
        let mut job = Job {
            store,
            confined: None,
            summary: Vec::new(),
            finalize_in_flight: false,
            finalize_retry_at: 0,
            finalize_attempts: 0,
            id: JobId(0),
            priority: priority.clamp(1, 100),
            pass: 0,
            table: TaskTable::new(lease_ms, spec.tasks.max_failures),
            state: JobState::Labelling,
            label_tasks: 0,
            shards: BTreeMap::new(),
            outcomes: BTreeMap::new(),
            published: BTreeMap::new(),
            split_plan: None,
            first_shard_task: SHARD_TASK_BASE,
            phase_ms: [(Some(now_ms), None), (None, None)],
            spec,
        };
        let n = job.spec.generation.scene_count();
        let per = u64::from(job.spec.tasks.scenes_per_task).max(1);
        job.label_tasks = n.div_ceil(per);
        let rows: BTreeMap<u64, &TaskRow> = rows.iter().map(|r| (r.task, r)).collect();
        for t in 1..=job.label_tasks {
            job.restore(TaskId(t), rows.get(&t).copied())?;
        }
        job.plan_if_labelled(now_ms)?;
        if job.state == JobState::Rendering {
            let ids: Vec<TaskId> = job.shards.keys().copied().collect();
            for id in ids {
                job.restore(id, rows.get(&id.0).copied())?;
            }
        }
        Ok(job)
    }

    /// Puts a task in the table in its recorded state (pending when none).
    fn restore(&mut self, id: TaskId, row: Option<&TaskRow>) -> Result<()> {
        let Some(row) = row else {
            self.table.insert(id, TaskState::Pending, 0);
            return Ok(());
        };
        match row.state {
            StoredTaskState::Done => {
                self.restore_result(id, &row.result)?;
                self.table.insert(id, TaskState::Done, row.failures);
            }
            StoredTaskState::Quarantined => self.table.insert(
                id,
                TaskState::Quarantined {
                    error: row.error.clone(),
                },
                row.failures,
            ),
            StoredTaskState::Pending => self.table.insert(id, TaskState::Pending, row.failures),
        }
        Ok(())
    }

    fn work(&self, id: TaskId) -> Option<Work<'_>> {
        if (1..=self.label_tasks).contains(&id.0) {
            let per = u64::from(self.spec.tasks.scenes_per_task).max(1);
            let first = (id.0 - 1) * per;
            let n = self.spec.generation.scene_count();
            return Some(Work::Label {
                first,
                count: per.min(n.saturating_sub(first)),
            });
        }
        self.shards.get(&id).map(Work::Shard)
    }

    /// Confines the coordinator's writes to a local output to its allowed root.
    pub fn confine(&mut self, confined: Confined) {
        self.confined = Some(confined);
    }

    /// What a job of this spec may cost the coordinator in memory at most, for admission: its
    /// tasks' slots and the label results it keeps (see [`BYTES_PER_SCENE`]).
    pub fn memory_estimate(spec: &ResolvedSpec) -> u64 {
        let scenes = spec.generation.scene_count();
        let per = u64::from(spec.tasks.scenes_per_task).max(1);
        let tasks = scenes.div_ceil(per) + scenes; // at most one shard task per scene
        scenes
            .saturating_mul(BYTES_PER_SCENE)
            .saturating_add(tasks.saturating_mul(BYTES_PER_TASK))
    }

    /// The document of a task.
    pub fn document(&self, id: TaskId, attempt: LeaseId) -> Result<(bool, TaskDoc)> {
        let work = self
            .work(id)
            .ok_or_else(|| CoordError::request("task_id", format!("unknown task {}", id.0)))?;
        let doc = match work {
            Work::Label { first, count } => TaskDoc::Label {
                generation: self.spec.generation.clone(),
                first,
                count,
            },
            Work::Shard(task) => TaskDoc::Shard {
                generation: self.spec.generation.clone(),
                render: self.spec.render.clone(),
                tmp: self.spec.out.join(&self.temp_rel(task, attempt)),
                task: task.clone(),
            },
        };
        Ok((matches!(work, Work::Label { .. }), doc))
    }

    /// Unique to (task, attempt): a retried or duplicated task never writes over another's file.
    fn temp_rel(&self, task: &ShardTask, attempt: LeaseId) -> String {
        ds::temp_rel(&task.path, &format!("a{:x}", attempt.0))
    }

    /// Replays a committed result after a restart (nothing to publish).
    fn restore_result(&mut self, id: TaskId, result: &[u8]) -> Result<()> {
        let bad = |m: String| CoordError::request("result", m);
        match self.work(id) {
            Some(Work::Label { .. }) => {
                let r: LabelResult = serde_json::from_slice(result)
                    .map_err(|e| bad(format!("not a label result: {e}")))?;
                self.take_label(id, r)
            }
            Some(Work::Shard(task)) => {
                let e: ShardEntry = serde_json::from_slice(result)
                    .map_err(|e| bad(format!("not a shard entry: {e}")))?;
                if e.path != task.path {
                    return Err(bad(format!(
                        "recorded shard {} is not {}",
                        e.path, task.path
                    )));
                }
                self.published.insert(id, e);
                Ok(())
            }
            None => Err(bad(format!("unknown task {}", id.0))),
        }
    }

    /// Validates a label result against its task's scene range and keeps it.
    fn take_label(&mut self, id: TaskId, r: LabelResult) -> Result<()> {
        let bad = |m: String| CoordError::request("result", m);
        let Some(Work::Label { first, count }) = self.work(id) else {
            return Err(bad(format!("task {} is not a label task", id.0)));
        };
        let in_order = r.outcomes.len() as u64 == count
            && r.outcomes
                .iter()
                .zip(first..)
                .all(|(o, want)| o.id().0 == want);
        if !in_order {
            let got: Vec<u64> = r.outcomes.iter().map(|o| o.id().0).collect();
            return Err(bad(format!(
                "label result covers scenes {:?}, the task is {first}..{}",
                got.first()..got.last(),
                first + count
            )));
        }
        self.outcomes.insert(id, r.outcomes);
        Ok(())
    }

    /// True for a phase-2 task.
    pub fn is_shard_task(&self, id: TaskId) -> bool {
        self.shards.contains_key(&id)
    }

    /// A label task's result: validated and returned as the row to commit (the state store
    /// keeps it as JSON).
    pub fn accept_label(&mut self, id: TaskId, result: TaskResult) -> Result<TaskRow> {
        let TaskResult::Label(r) = result else {
            return Err(CoordError::request(
                "result",
                "a shard result for a label task",
            ));
        };
        let bytes =
            serde_json::to_vec(&r).map_err(|e| CoordError::request("result", e.to_string()))?;
        self.take_label(id, r)?;
        Ok(self.done_row(id, bytes))
    }

    fn done_row(&self, id: TaskId, result: Vec<u8>) -> TaskRow {
        TaskRow {
            task: id.0,
            state: StoredTaskState::Done,
            failures: self.table.get(id).map_or(0, |t| t.failures),
            result,
            error: String::new(),
        }
    }

    /// A shard task's result document: checked against the task, and the publication to
    /// carry out (the file itself is checked there, outside the lock).
    pub fn publish_effect(
        &self,
        id: TaskId,
        lease: LeaseId,
        worker: WorkerId,
        r: &ShardResult,
    ) -> Result<PublishShard> {
        let bad = |m: String| CoordError::request("result", m);
        let Some(task) = self.shards.get(&id) else {
            return Err(bad(format!("task {} is not a shard task", id.0)));
        };
        if r.scenarios != task.scenarios() as u64 || r.positives > r.scenarios {
            return Err(bad(format!(
                "{} scenarios ({} stable), the task lists {}",
                r.scenarios,
                r.positives,
                task.scenarios()
            )));
        }
        let sha_ok = r.sha256.len() == 64 && r.sha256.bytes().all(|b| b.is_ascii_hexdigit());
        if !sha_ok {
            return Err(bad("sha256: expected 64 hex digits".into()));
        }
        Ok(PublishShard {
            job: self.id,
            task: id,
            lease,
            worker,
            store: self.store.clone(),
            confined: self.confined.clone(),
            tmp: self.temp_rel(task, lease),
            expect: ShardEntry {
                path: task.path.clone(),
                bytes: r.bytes,
                sha256: r.sha256.to_ascii_lowercase(),
                scenarios: r.scenarios,
                positives: r.positives,
            },
        })
    }

    /// A shard was published: the row to commit.
    pub fn shard_published(&mut self, id: TaskId, entry: ShardEntry) -> Result<TaskRow> {
        let bytes =
            serde_json::to_vec(&entry).map_err(|e| CoordError::request("result", e.to_string()))?;
        self.published.insert(id, entry);
        Ok(self.done_row(id, bytes))
    }

    /// Progress per phase.
    pub fn phases(&self, now_ms: u64) -> Vec<PhaseView> {
        let mut out = Vec::new();
        for (k, name) in ["label", "shard"].iter().enumerate() {
            let mut v = PhaseView {
                name: (*name).into(),
                ..PhaseView::default()
            };
            // From the table's maintained counters: a status costs the same for ten tasks
            // or a million.
            let range = if k == 0 {
                0..SHARD_TASK_BASE
            } else {
                SHARD_TASK_BASE..u64::MAX
            };
            let c = self.table.counts_in(range);
            (v.total, v.done, v.running, v.quarantined) =
                (c.total, c.done, c.running, c.quarantined);
            if let (Some(a), b) = self.phase_ms[k] {
                v.elapsed_s = (b.unwrap_or(now_ms).saturating_sub(a)) as f64 / 1000.0;
            }
            out.push(v);
        }
        out
    }

    /// The labels committed so far, counted per split once the split is planned (`unsplit`
    /// before): what the console's job page draws while the job runs. O(scenarios), under
    /// the caller's lock; the console caches it per committed label task.
    pub fn label_stats(&self) -> farm_report::LabelStats {
        let mut stats = farm_report::LabelStats::new();
        for outcomes in self.outcomes.values() {
            for o in outcomes {
                let SceneOutcome::Labelled {
                    scene, scenarios, ..
                } = o
                else {
                    continue;
                };
                let split = self
                    .split_plan
                    .as_ref()
                    .and_then(|p| p.scenes.get(&scene.id))
                    .map_or("unsplit", |s| s.as_str());
                for l in scenarios {
                    stats.add(split, l);
                }
            }
        }
        stats
    }

    /// Label tasks committed (the console's cache key for [`Job::label_stats`]).
    pub fn labels_committed(&self) -> usize {
        self.outcomes.len()
    }

    /// The job's spec, as resolved.
    pub fn spec(&self) -> &ResolvedSpec {
        &self.spec
    }

    /// Per-split counts of the published dataset; empty before the manifest is written.
    pub fn splits(&self) -> &[SplitSummary] {
        &self.summary
    }

    /// A quarantine row to commit.
    pub fn quarantine_row(&self, id: TaskId) -> Option<TaskRow> {
        let t = self.table.get(id)?;
        let (state, error) = match &t.state {
            TaskState::Quarantined { error } => (StoredTaskState::Quarantined, error.clone()),
            _ => (
                StoredTaskState::Pending,
                t.last_error.clone().unwrap_or_default(),
            ),
        };
        Some(TaskRow {
            task: id.0,
            state,
            failures: t.failures,
            result: Vec::new(),
            error,
        })
    }
}
