//! Leases as plain code: a table of tasks, each pending, leased (to a worker, with a fencing
//! token and a deadline), publishing (the coordinator is moving the result into place, under
//! its own deadline), done or quarantined. No tonic, no SQLite, no wall clock — every call
//! takes `now` in milliseconds, so tests drive expiry with a fake clock.
//!
//! Fencing: the caller draws every [`LeaseId`] at random (64 bits, coordinator-wide: see
//! `core::Coordinator::lease`), and a lease is bound to the worker that took it. A call for any
//! lease but the task's current one — an expired lease, a reassigned one, one issued before a
//! crash, another worker's — is refused.
//!
//! Memory: a task costs a few bytes while it waits or after it ends (tasks are numbered densely
//! within a phase, so a slot in a vector holds its state); only open leases and failed tasks
//! carry more (docs/benchmarks.md, "Coordinator memory").

use std::collections::{BTreeSet, HashMap};

mod lease;

pub use crate::ids::{LeaseId, TaskId, WorkerId};

/// Where a task stands.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TaskState {
    /// Waiting for a worker.
    Pending,
    /// Held by a worker until `deadline_ms` unless extended.
    Leased {
        /// The holder.
        worker: WorkerId,
        /// The fencing token.
        lease: LeaseId,
        /// Expiry.
        deadline_ms: u64,
    },
    /// The worker reported success and the coordinator is publishing the result outside its
    /// lock: the worker's heartbeats no longer matter (the coordinator is working), and only
    /// [`TaskTable::complete`] or [`TaskTable::unpublish`] with the same lease end it — or the
    /// publication deadline, which requeues it as a failure.
    Publishing {
        /// The holder.
        worker: WorkerId,
        /// The fencing token.
        lease: LeaseId,
    },
    /// Finished and committed.
    Done,
    /// Given up after repeated failures.
    Quarantined {
        /// The last error.
        error: String,
    },
}

/// One task, as [`TaskTable::get`] shows it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Task {
    /// Its id.
    pub id: TaskId,
    /// Its state.
    pub state: TaskState,
    /// Failures so far (errors and expired leases; hand-backs do not count).
    pub failures: u32,
    /// The last failure's message.
    pub last_error: Option<String>,
}

/// Why a lease operation was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Refusal {
    /// No such task.
    #[error("unknown task {0}")]
    UnknownTask(u64),
    /// The lease is not the task's current one (expired, reassigned, another job's, or from
    /// before a restart).
    #[error("stale lease {given:016x} for task {task}: the task is no longer held by it")]
    Stale {
        /// The task.
        task: u64,
        /// The token presented.
        given: u64,
    },
    /// The lease is current but held by another worker.
    #[error("lease {given:016x} of task {task} is held by another worker")]
    NotHolder {
        /// The task.
        task: u64,
        /// The token presented.
        given: u64,
    },
    /// The job was cancelled.
    #[error("job cancelled")]
    Cancelled,
}

impl Refusal {
    /// A short label for metrics.
    pub fn reason(&self) -> &'static str {
        match self {
            Refusal::UnknownTask(_) => "unknown_task",
            Refusal::Stale { .. } => "stale",
            Refusal::NotHolder { .. } => "not_holder",
            Refusal::Cancelled => "cancelled",
        }
    }
}

/// Why a lease ended unfinished.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FailKind {
    /// The task failed: counts toward quarantine.
    Task,
    /// The worker's machine failed (disk full, read-only, I/O error): retried, not counted.
    Environment,
    /// The worker is stopping and gave the lease back: retried, not counted.
    HandedBack,
}

/// What a failure did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FailOutcome {
    /// Back in the queue.
    Requeued,
    /// Quarantined: the job goes on without it.
    Quarantined,
}

/// A granted lease.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Grant {
    /// The task.
    pub task: TaskId,
    /// Its fencing token.
    pub lease: LeaseId,
    /// Expiry unless extended.
    pub deadline_ms: u64,
}

/// Task counts, kept up to date on every transition (no scan).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    /// Every task.
    pub total: u64,
    /// Waiting for a worker.
    pub pending: u64,
    /// Leased or publishing.
    pub running: u64,
    /// Committed.
    pub done: u64,
    /// Given up.
    pub quarantined: u64,
}

impl Counts {
    fn add(&mut self, o: &Counts) {
        self.total += o.total;
        self.pending += o.pending;
        self.running += o.running;
        self.done += o.done;
        self.quarantined += o.quarantined;
    }

    fn bump(&mut self, code: Code, up: bool) {
        let c = match code {
            Code::Pending => &mut self.pending,
            Code::Leased | Code::Publishing => &mut self.running,
            Code::Done => &mut self.done,
            Code::Quarantined => &mut self.quarantined,
        };
        if up {
            *c += 1;
        } else {
            *c -= 1;
        }
    }
}

/// A publication not finished this long after the worker's report is requeued (as a failure,
/// so a store that stalls every time gets the task quarantined, visibly): hashing and moving
/// even a 4 GiB shard on slow object storage fits well inside it.
pub const PUBLISH_DEADLINE_MS: u64 = 10 * 60 * 1000;

/// A task's state without its data: one byte in its slot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Code {
    Pending,
    Leased,
    Publishing,
    Done,
    Quarantined,
}

/// The part of a task every task has.
#[derive(Debug, Clone, Copy)]
struct Slot {
    code: Code,
    failures: u16,
}

/// A run of consecutive task ids (one job phase).
#[derive(Debug, Clone)]
struct Segment {
    base: u64,
    slots: Vec<Slot>,
    counts: Counts,
}

/// An open lease's data (leased or publishing tasks only).
#[derive(Debug, Clone, Copy)]
struct Live {
    worker: WorkerId,
    lease: LeaseId,
    deadline_ms: u64,
    /// When the attempt began: no heartbeat extends it past `started_ms + attempt_cap_ms`.
    started_ms: u64,
}

/// The lease table of one job. Every lease operation is O(log n) in the open leases, and a
/// task that is not leased costs one slot.
#[derive(Debug, Clone)]
pub struct TaskTable {
    segments: Vec<Segment>,
    live: HashMap<TaskId, Live>,
    /// Failure messages (the last one; the quarantine reason), of failed tasks only.
    errors: HashMap<TaskId, String>,
    /// Requeued tasks below the cursor; tasks at or above it are found by scanning slots.
    retry: BTreeSet<TaskId>,
    /// (segment, slot) below which every pending task is in `retry`.
    cursor: (usize, usize),
    deadlines: BTreeSet<(u64, TaskId)>,
    per_worker: HashMap<WorkerId, u32>,
    lease_ms: u64,
    publish_ms: u64,
    attempt_cap_ms: u64,
    max_failures: u32,
    cancelled: bool,
}

impl TaskTable {
    /// An empty table.
    pub fn new(lease_ms: u64, max_failures: u32) -> Self {
        debug_assert!(max_failures >= 1);
        TaskTable {
            segments: Vec::new(),
            live: HashMap::new(),
            errors: HashMap::new(),
            retry: BTreeSet::new(),
            cursor: (0, 0),
            deadlines: BTreeSet::new(),
            per_worker: HashMap::new(),
            lease_ms,
            publish_ms: PUBLISH_DEADLINE_MS,
            attempt_cap_ms: u64::MAX,
            max_failures,
            cancelled: false,
        }
    }

    /// Sets the longest one attempt may hold its lease, heartbeats or not: past it the lease
    /// expires like one whose worker fell silent.
    pub fn set_attempt_cap(&mut self, ms: u64) {
        self.attempt_cap_ms = ms.max(1);
    }

    /// Sets the publication deadline (see [`PUBLISH_DEADLINE_MS`]).
    pub fn set_publish_deadline(&mut self, ms: u64) {
        self.publish_ms = ms.max(1);
    }

    fn locate(&self, id: TaskId) -> Option<(usize, usize)> {
        let s = self
            .segments
            .partition_point(|s| s.base <= id.0)
            .checked_sub(1)?;
        let seg = &self.segments[s];
        let i = usize::try_from(id.0 - seg.base).ok()?;
        (i < seg.slots.len()).then_some((s, i))
    }

    fn slot(&self, id: TaskId) -> Option<Slot> {
        let (s, i) = self.locate(id)?;
        Some(self.segments[s].slots[i])
    }

    fn below_cursor(&self, (s, i): (usize, usize)) -> bool {
        (s, i) < self.cursor
    }

    /// Moves a task to `code` (with its lease data when open), keeping the indexes in step.
    fn set_state(&mut self, id: TaskId, code: Code, live: Option<Live>) {
        let Some((s, i)) = self.locate(id) else {
            return;
        };
        let old = self.segments[s].slots[i].code;
        match old {
            Code::Pending => {
                self.retry.remove(&id);
            }
            Code::Leased | Code::Publishing => {
                if let Some(l) = self.live.remove(&id) {
                    self.deadlines.remove(&(l.deadline_ms, id));
                    if let Some(n) = self.per_worker.get_mut(&l.worker) {
                        *n -= 1;
                        if *n == 0 {
                            self.per_worker.remove(&l.worker);
                        }
                    }
                }
            }
            Code::Done | Code::Quarantined => {}
        }
        match code {
            Code::Pending => {
                if self.below_cursor((s, i)) {
                    self.retry.insert(id);
                }
            }
            Code::Leased | Code::Publishing => {
                debug_assert!(live.is_some());
                if let Some(l) = live {
                    self.deadlines.insert((l.deadline_ms, id));
                    *self.per_worker.entry(l.worker).or_insert(0) += 1;
                    self.live.insert(id, l);
                }
            }
            Code::Done | Code::Quarantined => {}
        }
        let seg = &mut self.segments[s];
        seg.counts.bump(old, false);
        seg.counts.bump(code, true);
        seg.slots[i].code = code;
    }

    /// Adds a task in the given state (pending for new work; done or quarantined on recovery).
    /// Ids are dense within a phase: a task is added next to its predecessor, or opens a run.
    pub fn insert(&mut self, id: TaskId, state: TaskState, failures: u32) {
        let code = match &state {
            TaskState::Pending | TaskState::Leased { .. } | TaskState::Publishing { .. } => {
                Code::Pending
            }
            TaskState::Done => Code::Done,
            TaskState::Quarantined { .. } => Code::Quarantined,
        };
        if let TaskState::Quarantined { error } = state {
            self.errors.insert(id, error);
        }
        if self.slot(id).is_some() {
            // Recovery replaces a task's state: end the old one through the indexes.
            self.set_state(id, Code::Done, None);
            if let Some((s, i)) = self.locate(id) {
                self.segments[s].slots[i].failures = clamp_failures(failures);
            }
            self.set_state(id, code, None);
            return;
        }
        let slot = Slot {
            code: Code::Done,
            failures: clamp_failures(failures),
        };
        let fits = self
            .segments
            .last()
            .is_some_and(|s| s.base + s.slots.len() as u64 == id.0);
        if !fits {
            debug_assert!(self.segments.last().is_none_or(|s| s.base < id.0));
            self.segments.push(Segment {
                base: id.0,
                slots: Vec::new(),
                counts: Counts::default(),
            });
        }
        if let Some(seg) = self.segments.last_mut() {
            seg.slots.push(slot);
            seg.counts.total += 1;
            seg.counts.done += 1;
        }
        self.set_state(id, code, None);
    }

    /// A task.
    pub fn get(&self, id: TaskId) -> Option<Task> {
        let slot = self.slot(id)?;
        let live = self.live.get(&id);
        let state = match (slot.code, live) {
            (Code::Pending, _) => TaskState::Pending,
            (Code::Leased, Some(l)) => TaskState::Leased {
                worker: l.worker,
                lease: l.lease,
                deadline_ms: l.deadline_ms,
            },
            (Code::Publishing, Some(l)) => TaskState::Publishing {
                worker: l.worker,
                lease: l.lease,
            },
            (Code::Leased | Code::Publishing, None) => TaskState::Pending,
            (Code::Done, _) => TaskState::Done,
            (Code::Quarantined, _) => TaskState::Quarantined {
                error: self.errors.get(&id).cloned().unwrap_or_default(),
            },
        };
        Some(Task {
            id,
            state,
            failures: u32::from(slot.failures),
            last_error: self.errors.get(&id).cloned(),
        })
    }

    /// The quarantined tasks with their reasons, by id.
    pub fn quarantined(&self) -> Vec<(TaskId, String)> {
        let mut out: Vec<(TaskId, String)> = self
            .errors
            .iter()
            .filter(|(id, _)| self.slot(**id).is_some_and(|s| s.code == Code::Quarantined))
            .map(|(id, e)| (*id, e.clone()))
            .collect();
        out.sort_by_key(|(id, _)| *id);
        out
    }

    /// True once cancelled.
    pub fn is_cancelled(&self) -> bool {
        self.cancelled
    }

    /// True when some task waits for a worker.
    pub fn has_pending(&self) -> bool {
        !self.cancelled && self.segments.iter().any(|s| s.counts.pending > 0)
    }

    /// Counts of the tasks with an id in `range`, from the maintained per-run counters (a run
    /// straddling the range's ends is counted slot by slot).
    pub fn counts_in(&self, range: std::ops::Range<u64>) -> Counts {
        let mut c = Counts::default();
        for seg in &self.segments {
            let end = seg.base + seg.slots.len() as u64;
            if end <= range.start || seg.base >= range.end {
                continue;
            }
            if seg.base >= range.start && end <= range.end {
                c.add(&seg.counts);
                continue;
            }
            for (i, slot) in seg.slots.iter().enumerate() {
                if range.contains(&(seg.base + i as u64)) {
                    c.total += 1;
                    c.bump(slot.code, true);
                }
            }
        }
        c
    }

    /// True when some task with an id in `range` is pending, leased or publishing.
    pub fn any_open(&self, range: std::ops::Range<u64>) -> bool {
        let c = self.counts_in(range);
        c.pending + c.running > 0
    }

    /// Leases held by `worker` in this table.
    pub fn held_by(&self, worker: WorkerId) -> u32 {
        self.per_worker.get(&worker).copied().unwrap_or(0)
    }

    /// Requeues (or quarantines) every lease and publication past its deadline; returns the
    /// tasks affected.
    pub fn expire(&mut self, now_ms: u64) -> Vec<(TaskId, FailOutcome)> {
        let mut out = Vec::new();
        while let Some(&(deadline, id)) = self.deadlines.first() {
            if deadline > now_ms {
                break;
            }
            let (code, live) = (self.slot(id).map(|s| s.code), self.live.get(&id).copied());
            let error = match (code, live) {
                (Some(Code::Publishing), _) => format!(
                    "publishing the result did not finish within {} s",
                    self.publish_ms / 1000
                ),
                (_, Some(l))
                    if l.deadline_ms >= l.started_ms.saturating_add(self.attempt_cap_ms) =>
                {
                    format!(
                        "the attempt ran past the coordinator's cap of {} s on one lease (heartbeats do not extend it)",
                        self.attempt_cap_ms / 1000
                    )
                }
                _ => "lease expired".to_string(),
            };
            out.push((id, self.count_failure(id, error)));
        }
        out
    }

    fn count_failure(&mut self, id: TaskId, error: String) -> FailOutcome {
        let Some((s, i)) = self.locate(id) else {
            return FailOutcome::Requeued;
        };
        let slot = &mut self.segments[s].slots[i];
        slot.failures = slot.failures.saturating_add(1);
        let failed = u32::from(slot.failures);
        self.errors.insert(id, error);
        if failed >= self.max_failures {
            self.set_state(id, Code::Quarantined, None);
            FailOutcome::Quarantined
        } else {
            self.set_state(id, Code::Pending, None);
            FailOutcome::Requeued
        }
    }

    /// The first pending task: a requeued one below the cursor, or the next one the cursor
    /// finds (it only moves forward, so a scan costs O(1) amortised).
    fn first_pending(&mut self) -> Option<TaskId> {
        let (mut s, mut i) = self.cursor;
        while let Some(seg) = self.segments.get(s) {
            match seg.slots.get(i) {
                Some(slot) if slot.code == Code::Pending => break,
                Some(_) => i += 1,
                None => {
                    s += 1;
                    i = 0;
                }
            }
        }
        self.cursor = (s, i);
        let ahead = self
            .segments
            .get(s)
            .and_then(|seg| seg.slots.get(i).map(|_| TaskId(seg.base + i as u64)));
        match (self.retry.first().copied(), ahead) {
            (Some(r), Some(a)) => Some(r.min(a)),
            (r, a) => r.or(a),
        }
    }

    /// Stops leasing; current leases are refused from now on.
    pub fn cancel(&mut self) {
        self.cancelled = true;
    }

    /// Counts, from the maintained counters.
    pub fn counts(&self) -> Counts {
        let mut c = Counts::default();
        for s in &self.segments {
            c.add(&s.counts);
        }
        c
    }

    /// True when every task is done or quarantined.
    pub fn settled(&self) -> bool {
        let c = self.counts();
        c.pending + c.running == 0
    }
}

fn clamp_failures(n: u32) -> u16 {
    u16::try_from(n).unwrap_or(u16::MAX)
}

#[cfg(test)]
mod tests;
