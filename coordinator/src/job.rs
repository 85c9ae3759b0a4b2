//! One job's life (design §1) as plain code: phase 1 label tasks over scene ranges; once every
//! one is settled, the split plan and the shard tasks (fixed scenario lists); once those are
//! settled, `manifest.json`. Results are validated here; what needs the store (publishing a
//! shard, the final files) leaves as an [`Effect`] and comes back as an event, so nothing here
//! blocks on I/O. A job is rebuilt after a restart from its spec and its committed task rows
//! alone: planning is deterministic. Of its label results it keeps per-scene tallies only
//! ([`tally`]); the results stay in the state database ([`JobRows`]), read back per shard task
//! when it is leased and once, in task order, for the manifest.

use crate::states::StoredTaskState;
use farm_rpc::view::{JobStateName, PhaseView, SplitSummary};
use std::collections::BTreeMap;

use farm_dataset::{Manifest, ShardEntry, Store};
use farm_plan::shard_plan::{self as ds, ShardOutline, ShardPlan};
use farm_plan::split::slots::{Scenarios, SlotSplit};
use farm_plan::split::Split;
use farm_plan::task_doc::{LabelResult, ShardResult, TaskDoc, TaskResult};
use farm_plan::SceneOutcome;

use crate::confined::Confined;
use crate::effects::{Effect, Finalize, PublishShard};
use crate::error::{CoordError, Result};
use crate::ids::{JobId, WorkerId};
use crate::state_db::TaskRow;
use crate::tasks::{LeaseId, TaskId, TaskState, TaskTable};
use farm_plan::ResolvedSpec;

mod phases;
mod shards;
mod tally;

pub use crate::state_db::{JobRows, NoRows};
use tally::Tally;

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
/// label tasks hold no per-task work in memory; a shard task is its place in the shard plan.
#[derive(Debug, Clone, Copy)]
enum Work {
    Label { first: u64, count: u64 },
    Shard(usize, ShardOutline),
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
    /// Every committed scene's kind and scenario stability.
    tally: Tally,
    /// The console's label counts, all "unsplit" (per split from the tallies once planned).
    stats: farm_report::LabelStats,
    /// Label tasks committed.
    labels_committed: usize,
    /// Phase 2's plan: the split of every scene, and the shards (tasks from
    /// [`SHARD_TASK_BASE`], in plan order).
    split: Option<SlotSplit>,
    shards: Option<ShardPlan>,
    published: BTreeMap<TaskId, ShardEntry>,
    phase_ms: [(Option<u64>, Option<u64>); 2],
}

/// First task id of phase 2 is above every phase-1 id.
const SHARD_TASK_BASE: u64 = 1 << 32;

/// Coordinator memory one scene of a running job may hold at most: its tally, and the split
/// and shard planners' working set at their peak, rounded up (docs/benchmarks.md,
/// "Coordinator memory"). Its labels stay in the state database.
pub const BYTES_PER_SCENE: u64 = 128;
/// A physics-only job writes `labels.jsonl` from memory: per scene, its labels as JSON,
/// rounded up from the demo preset's (docs/benchmarks.md, "Coordinator memory").
pub const LABELS_ONLY_BYTES_PER_SCENE: u64 = 4096;
/// Per task: a slot in the lease table, rounded up (docs/benchmarks.md, "Coordinator memory").
pub const BYTES_PER_TASK: u64 = 8;

impl Job {
    /// A new job (the id is set by the caller). Only memory: the spec's size was bounded at
    /// admission, and nothing here touches the output.
    pub fn new(spec: ResolvedSpec, priority: u32, now_ms: u64) -> Result<Self> {
        Self::build(spec, priority, &NoRows, now_ms)
    }

    /// A job rebuilt from its committed task rows, read once in task order (none for a new
    /// job); the id is set by the caller.
    pub fn build(
        spec: ResolvedSpec,
        priority: u32,
        rows: &dyn JobRows,
        now_ms: u64,
    ) -> Result<Self> {
        // Bounded at parse time (tasks.lease_s ≤ one day), so this cannot overflow.
        let lease_ms = (spec.tasks.lease_s * 1000.0) as u64;
        let store = Store::open(&spec.out)?;
        let n = spec.generation.scene_count();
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
            tally: Tally::new(n)?,
            stats: farm_report::LabelStats::new(),
            labels_committed: 0,
            split: None,
            shards: None,
            published: BTreeMap::new(),
            phase_ms: [(Some(now_ms), None), (None, None)],
            spec,
        };
        let per = u64::from(job.spec.tasks.scenes_per_task).max(1);
        job.label_tasks = n.div_ceil(per);
        // Rows come in task order: label tasks (pending where no row), then, once every
        // label task is in and phase 2 is planned, shard tasks.
        let mut next = 1u64;
        let mut planned = false;
        rows.each(&mut |row| {
            if row.task == 0 {
                return Ok(());
            }
            if row.task <= job.label_tasks {
                for t in next..row.task {
                    job.table.insert(TaskId(t), TaskState::Pending, 0);
                }
                job.restore(TaskId(row.task), Some(&row))?;
                next = row.task + 1;
                return Ok(());
            }
            if row.task < SHARD_TASK_BASE {
                return Ok(());
            }
            if !planned {
                job.finish_label_restore(next, now_ms)?;
                (next, planned) = (job.label_tasks + 1, true);
            }
            if job.state == JobState::Rendering && job.work(TaskId(row.task)).is_some() {
                job.restore(TaskId(row.task), Some(&row))?;
            }
            Ok(())
        })?;
        if !planned {
            job.finish_label_restore(next, now_ms)?;
        }
        Ok(job)
    }

    /// The label tasks without a row are pending; phase 2 is planned if phase 1 is settled
    /// (every shard task pending, before any shard row is restored over it).
    fn finish_label_restore(&mut self, next: u64, now_ms: u64) -> Result<()> {
        for t in next..=self.label_tasks {
            self.table.insert(TaskId(t), TaskState::Pending, 0);
        }
        self.plan_if_labelled(now_ms)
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

    fn work(&self, id: TaskId) -> Option<Work> {
        if (1..=self.label_tasks).contains(&id.0) {
            let per = u64::from(self.spec.tasks.scenes_per_task).max(1);
            let first = (id.0 - 1) * per;
            let n = self.spec.generation.scene_count();
            return Some(Work::Label {
                first,
                count: per.min(n.saturating_sub(first)),
            });
        }
        let i = usize::try_from(id.0.checked_sub(SHARD_TASK_BASE)?).ok()?;
        let sh = self.shards.as_ref()?.shards.get(i)?;
        Some(Work::Shard(i, *sh))
    }

    /// Confines the coordinator's writes to a local output to its allowed root.
    pub fn confine(&mut self, confined: Confined) {
        self.confined = Some(confined);
    }

    /// What a job of this spec may cost the coordinator in memory at most, for admission: its
    /// tasks' slots and what it keeps per scene (see [`BYTES_PER_SCENE`]).
    pub fn memory_estimate(spec: &ResolvedSpec) -> u64 {
        let scenes = spec.generation.scene_count();
        let per = u64::from(spec.tasks.scenes_per_task).max(1);
        let tasks = scenes.div_ceil(per) + scenes; // at most one shard task per scene
        let per_scene = if spec.labels_only {
            LABELS_ONLY_BYTES_PER_SCENE
        } else {
            BYTES_PER_SCENE
        };
        scenes
            .saturating_mul(per_scene)
            .saturating_add(tasks.saturating_mul(BYTES_PER_TASK))
    }

    /// Replays a committed result after a restart (nothing to publish).
    fn restore_result(&mut self, id: TaskId, result: &[u8]) -> Result<()> {
        let bad = |m: String| CoordError::request("result", m);
        match self.work(id) {
            Some(Work::Label { .. }) => {
                let r: LabelResult = serde_json::from_slice(result)
                    .map_err(|e| bad(format!("not a label result: {e}")))?;
                self.check_label(id, &r)?;
                self.take_label(&r)
            }
            Some(Work::Shard(_, sh)) => {
                let e: ShardEntry = serde_json::from_slice(result)
                    .map_err(|e| bad(format!("not a shard entry: {e}")))?;
                if e.path != sh.path() {
                    return Err(bad(format!(
                        "recorded shard {} is not {}",
                        e.path,
                        sh.path()
                    )));
                }
                self.published.insert(id, e);
                Ok(())
            }
            None => Err(bad(format!("unknown task {}", id.0))),
        }
    }

    /// Checks a label result against its task's scene range.
    fn check_label(&self, id: TaskId, r: &LabelResult) -> Result<()> {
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
        // The tallies' checks (once each, targets in block order), before anything is counted.
        for o in &r.outcomes {
            self.tally.check(o)?;
        }
        Ok(())
    }

    /// Counts a checked label result's scenes.
    fn take_label(&mut self, r: &LabelResult) -> Result<()> {
        for o in &r.outcomes {
            self.tally.add(o)?;
            if let SceneOutcome::Labelled { scenarios, .. } = o {
                for l in scenarios {
                    self.stats.add("unsplit", l);
                }
            }
        }
        self.labels_committed += 1;
        Ok(())
    }

    /// True for a phase-2 task.
    pub fn is_shard_task(&self, id: TaskId) -> bool {
        matches!(self.work(id), Some(Work::Shard(..)))
    }

    /// A label task's result: checked, counted, and returned as the row to commit (the state
    /// store keeps it as JSON; the job keeps its tallies).
    pub fn accept_label(&mut self, id: TaskId, result: TaskResult) -> Result<TaskRow> {
        let TaskResult::Label(r) = result else {
            return Err(CoordError::request(
                "result",
                "a shard result for a label task",
            ));
        };
        self.check_label(id, &r)?;
        let bytes =
            serde_json::to_vec(&r).map_err(|e| CoordError::request("result", e.to_string()))?;
        self.take_label(&r)?;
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
    /// before): what the console's job page draws while the job runs. Kept as counts at each
    /// commit; once planned, the per-split balance is made from the tallies, O(scenes), under
    /// the caller's lock (the console caches it per committed label task).
    pub fn label_stats(&self) -> farm_report::LabelStats {
        let mut stats = self.stats.clone();
        let Some(split) = &self.split else {
            return stats;
        };
        stats.clear_balance();
        let mut groups: BTreeMap<(Split, farm_schemas::SceneKind, u32), (u64, u64)> =
            BTreeMap::new();
        for slot in 0..self.tally.slots() {
            let Some(s) = split.split(slot) else {
                continue;
            };
            let (stable, n) = self.tally.counts(slot);
            let (kind, param) = self.tally.key(slot);
            let g = groups.entry((s, kind, param)).or_default();
            g.0 += u64::from(n);
            g.1 += u64::from(stable);
        }
        for ((s, kind, param), (n, stable)) in groups {
            stats.add_balance(s.as_str(), kind.as_str(), param, n, stable);
        }
        stats
    }

    /// Label tasks committed (the console's cache key for [`Job::label_stats`]).
    pub fn labels_committed(&self) -> usize {
        self.labels_committed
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

#[cfg(test)]
mod tests;
