//! Leases as plain code: a table of tasks, each pending, leased (to a worker, with a fencing
//! token and a deadline), publishing (the coordinator is moving the result into place), done or
//! quarantined. No tonic, no SQLite, no wall clock — every call takes `now` in milliseconds, so
//! tests drive expiry with a fake clock.
//!
//! Fencing: the caller draws every [`LeaseId`] at random (64 bits, coordinator-wide: see
//! `core::Coordinator::lease`), and a lease is bound to the worker that took it. A call for any
//! lease but the task's current one — an expired lease, a reassigned one, one issued before a
//! crash, another worker's — is refused.

use std::collections::{BTreeMap, BTreeSet};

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
    /// lock: the lease cannot expire meanwhile (the coordinator, not the worker, is working),
    /// and only [`TaskTable::complete`] or [`TaskTable::unpublish`] with the same lease end it.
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

/// One task.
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

/// The lease table of one job. Indexes (pending queue, deadlines, open set) keep every
/// operation O(log n): a job has tens of thousands of tasks and a lease must stay cheap.
#[derive(Debug, Clone)]
pub struct TaskTable {
    tasks: BTreeMap<TaskId, Task>,
    pending: BTreeSet<TaskId>,
    deadlines: BTreeSet<(u64, TaskId)>,
    open: BTreeSet<TaskId>,
    publishing: u64,
    quarantined: u64,
    lease_ms: u64,
    max_failures: u32,
    cancelled: bool,
}

impl TaskTable {
    /// An empty table.
    pub fn new(lease_ms: u64, max_failures: u32) -> Self {
        debug_assert!(max_failures >= 1);
        TaskTable {
            tasks: BTreeMap::new(),
            pending: BTreeSet::new(),
            deadlines: BTreeSet::new(),
            open: BTreeSet::new(),
            publishing: 0,
            quarantined: 0,
            lease_ms,
            max_failures,
            cancelled: false,
        }
    }

    /// Moves a task to `state`, keeping the indexes in step.
    fn set_state(&mut self, id: TaskId, state: TaskState) {
        let Some(t) = self.tasks.get_mut(&id) else {
            return;
        };
        match t.state {
            TaskState::Pending => {
                self.pending.remove(&id);
            }
            TaskState::Leased { deadline_ms, .. } => {
                self.deadlines.remove(&(deadline_ms, id));
            }
            TaskState::Publishing { .. } => self.publishing -= 1,
            TaskState::Quarantined { .. } => self.quarantined -= 1,
            TaskState::Done => {}
        }
        match state {
            TaskState::Pending => {
                self.pending.insert(id);
                self.open.insert(id);
            }
            TaskState::Leased { deadline_ms, .. } => {
                self.deadlines.insert((deadline_ms, id));
                self.open.insert(id);
            }
            TaskState::Publishing { .. } => {
                self.publishing += 1;
                self.open.insert(id);
            }
            TaskState::Quarantined { .. } => {
                self.quarantined += 1;
                self.open.remove(&id);
            }
            TaskState::Done => {
                self.open.remove(&id);
            }
        }
        t.state = state;
    }

    /// Adds a task in the given state (pending for new work; done or quarantined on recovery).
    pub fn insert(&mut self, id: TaskId, state: TaskState, failures: u32) {
        if self.tasks.contains_key(&id) {
            self.set_state(id, TaskState::Done);
        }
        self.tasks.insert(
            id,
            Task {
                id,
                state: TaskState::Done,
                failures,
                last_error: None,
            },
        );
        self.set_state(id, state);
    }

    /// A task.
    pub fn get(&self, id: TaskId) -> Option<&Task> {
        self.tasks.get(&id)
    }

    /// Every task, by id.
    pub fn tasks(&self) -> impl Iterator<Item = &Task> {
        self.tasks.values()
    }

    /// True once cancelled.
    pub fn is_cancelled(&self) -> bool {
        self.cancelled
    }

    /// True when some task waits for a worker.
    pub fn has_pending(&self) -> bool {
        !self.cancelled && !self.pending.is_empty()
    }

    /// True when some task with an id in `range` is pending, leased or publishing.
    pub fn any_open(&self, range: std::ops::Range<u64>) -> bool {
        self.open
            .range(TaskId(range.start)..TaskId(range.end))
            .next()
            .is_some()
    }

    /// Requeues (or quarantines) every lease past its deadline; returns the tasks affected.
    pub fn expire(&mut self, now_ms: u64) -> Vec<(TaskId, FailOutcome)> {
        let mut out = Vec::new();
        while let Some(&(deadline, id)) = self.deadlines.first() {
            if deadline > now_ms {
                break;
            }
            out.push((id, self.count_failure(id, "lease expired".into())));
        }
        out
    }

    fn count_failure(&mut self, id: TaskId, error: String) -> FailOutcome {
        let max = self.max_failures;
        let Some(t) = self.tasks.get_mut(&id) else {
            return FailOutcome::Requeued;
        };
        t.failures += 1;
        t.last_error = Some(error.clone());
        if t.failures >= max {
            self.set_state(id, TaskState::Quarantined { error });
            FailOutcome::Quarantined
        } else {
            self.set_state(id, TaskState::Pending);
            FailOutcome::Requeued
        }
    }

    /// Leases the first pending task to `worker` under the token `lease` (expiring overdue
    /// leases first).
    pub fn lease(&mut self, worker: WorkerId, lease: LeaseId, now_ms: u64) -> Option<Grant> {
        if self.cancelled {
            return None;
        }
        self.expire(now_ms);
        let id = *self.pending.first()?;
        let deadline_ms = now_ms.saturating_add(self.lease_ms);
        self.set_state(
            id,
            TaskState::Leased {
                worker,
                lease,
                deadline_ms,
            },
        );
        Some(Grant {
            task: id,
            lease,
            deadline_ms,
        })
    }

    /// Checks that `lease` is `task`'s current, unexpired lease and that `worker` holds it.
    pub fn check(
        &self,
        task: TaskId,
        lease: LeaseId,
        worker: WorkerId,
        now_ms: u64,
    ) -> Result<(), Refusal> {
        if self.cancelled {
            return Err(Refusal::Cancelled);
        }
        let t = self.tasks.get(&task).ok_or(Refusal::UnknownTask(task.0))?;
        match t.state {
            TaskState::Leased {
                lease: l,
                deadline_ms,
                worker: w,
            } if l == lease && deadline_ms > now_ms => {
                if w == worker {
                    Ok(())
                } else {
                    Err(Refusal::NotHolder {
                        task: task.0,
                        given: lease.0,
                    })
                }
            }
            _ => Err(Refusal::Stale {
                task: task.0,
                given: lease.0,
            }),
        }
    }

    /// Extends a lease; returns the new deadline.
    pub fn heartbeat(
        &mut self,
        task: TaskId,
        lease: LeaseId,
        worker: WorkerId,
        now_ms: u64,
    ) -> Result<u64, Refusal> {
        self.check(task, lease, worker, now_ms)?;
        let deadline_ms = now_ms.saturating_add(self.lease_ms);
        self.set_state(
            task,
            TaskState::Leased {
                worker,
                lease,
                deadline_ms,
            },
        );
        Ok(deadline_ms)
    }

    /// The worker reported success: the lease stops expiring while the coordinator publishes.
    pub fn begin_publish(
        &mut self,
        task: TaskId,
        lease: LeaseId,
        worker: WorkerId,
        now_ms: u64,
    ) -> Result<(), Refusal> {
        self.check(task, lease, worker, now_ms)?;
        self.set_state(task, TaskState::Publishing { worker, lease });
        Ok(())
    }

    fn check_publishing(&self, task: TaskId, lease: LeaseId) -> Result<(), Refusal> {
        let t = self.tasks.get(&task).ok_or(Refusal::UnknownTask(task.0))?;
        match t.state {
            TaskState::Publishing { lease: l, .. } if l == lease => Ok(()),
            _ => Err(Refusal::Stale {
                task: task.0,
                given: lease.0,
            }),
        }
    }

    /// Commits a completion: from a live lease (nothing to publish) or after publishing.
    pub fn complete(
        &mut self,
        task: TaskId,
        lease: LeaseId,
        worker: WorkerId,
        now_ms: u64,
    ) -> Result<(), Refusal> {
        if self.cancelled {
            return Err(Refusal::Cancelled);
        }
        if self.check_publishing(task, lease).is_err() {
            self.check(task, lease, worker, now_ms)?;
        }
        self.set_state(task, TaskState::Done);
        Ok(())
    }

    /// Publishing failed: the attempt ends as a failure of `kind` (see [`TaskTable::fail`]).
    pub fn unpublish(
        &mut self,
        task: TaskId,
        lease: LeaseId,
        error: &str,
        kind: FailKind,
    ) -> Result<FailOutcome, Refusal> {
        self.check_publishing(task, lease)?;
        Ok(self.end_attempt(task, error, kind))
    }

    fn end_attempt(&mut self, task: TaskId, error: &str, kind: FailKind) -> FailOutcome {
        if kind != FailKind::Task {
            self.set_state(task, TaskState::Pending);
            return FailOutcome::Requeued;
        }
        self.count_failure(task, error.to_string())
    }

    /// A failure report. Only [`FailKind::Task`] counts toward quarantine: a hand-back (a
    /// worker shutting down) or a failure of the worker's machine (disk full) says nothing
    /// about the task, and counting them would quarantine good work during an outage.
    pub fn fail(
        &mut self,
        task: TaskId,
        lease: LeaseId,
        worker: WorkerId,
        error: &str,
        kind: FailKind,
        now_ms: u64,
    ) -> Result<FailOutcome, Refusal> {
        self.check(task, lease, worker, now_ms)?;
        Ok(self.end_attempt(task, error, kind))
    }

    /// Stops leasing; current leases are refused from now on.
    pub fn cancel(&mut self) {
        self.cancelled = true;
    }

    /// Counts, in O(1).
    pub fn counts(&self) -> Counts {
        let total = self.tasks.len() as u64;
        let open = self.open.len() as u64;
        let pending = self.pending.len() as u64;
        Counts {
            total,
            pending,
            running: open - pending,
            done: total - open - self.quarantined,
            quarantined: self.quarantined,
        }
    }

    /// True when every task is done or quarantined.
    pub fn settled(&self) -> bool {
        self.open.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::{Clock, FakeClock};

    fn table(n: u64) -> TaskTable {
        let mut t = TaskTable::new(1000, 3);
        for i in 0..n {
            t.insert(TaskId(i), TaskState::Pending, 0);
        }
        t
    }

    const W1: WorkerId = WorkerId(1);
    const W2: WorkerId = WorkerId(2);

    /// Distinct tokens, as the coordinator's random source would give.
    fn tokens() -> impl FnMut() -> LeaseId {
        let mut n = 0x9e37_79b9_7f4a_7c15u64;
        move || {
            n = n
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            LeaseId(n)
        }
    }

    #[test]
    fn an_expired_lease_is_requeued_and_its_late_completion_refused() {
        let clock = FakeClock::default();
        let mut tok = tokens();
        let mut t = table(1);
        let g = t.lease(W1, tok(), clock.now_ms()).unwrap();
        assert_eq!(
            t.lease(W2, tok(), clock.now_ms()),
            None,
            "one task, already leased"
        );
        clock.advance(999);
        t.heartbeat(g.task, g.lease, W1, clock.now_ms()).unwrap();
        clock.advance(999);
        assert!(
            t.lease(W2, tok(), clock.now_ms()).is_none(),
            "heartbeat extended it"
        );
        clock.advance(2);
        let g2 = t
            .lease(W2, tok(), clock.now_ms())
            .expect("expired lease requeued");
        assert_eq!(g2.task, g.task);
        assert_ne!(g2.lease, g.lease);
        assert_eq!(t.get(g.task).unwrap().failures, 1);
        let late = t.complete(g.task, g.lease, W1, clock.now_ms());
        assert!(matches!(late, Err(Refusal::Stale { .. })), "{late:?}");
        t.complete(g2.task, g2.lease, W2, clock.now_ms()).unwrap();
        assert!(t.settled());
        // Completing twice is refused too: the task is no longer leased.
        assert!(t.complete(g2.task, g2.lease, W2, clock.now_ms()).is_err());
    }

    #[test]
    fn a_lease_answers_only_to_the_worker_that_took_it() {
        let clock = FakeClock::default();
        let mut tok = tokens();
        let mut t = table(1);
        let g = t.lease(W1, tok(), clock.now_ms()).unwrap();
        let now = clock.now_ms();
        let not_holder = Err(Refusal::NotHolder {
            task: g.task.0,
            given: g.lease.0,
        });
        assert_eq!(
            t.heartbeat(g.task, g.lease, W2, now).map(|_| ()),
            not_holder
        );
        assert_eq!(t.complete(g.task, g.lease, W2, now), not_holder);
        assert_eq!(
            t.fail(g.task, g.lease, W2, "x", FailKind::HandedBack, now)
                .map(|_| ()),
            not_holder
        );
        assert_eq!(t.begin_publish(g.task, g.lease, W2, now), not_holder);
        // The holder is untouched by all of it.
        assert_eq!(t.get(g.task).unwrap().failures, 0);
        t.complete(g.task, g.lease, W1, now).unwrap();
    }

    #[test]
    fn a_publishing_task_does_not_expire_and_ends_only_with_its_lease() {
        let clock = FakeClock::default();
        let mut tok = tokens();
        let mut t = table(1);
        let g = t.lease(W1, tok(), clock.now_ms()).unwrap();
        t.begin_publish(g.task, g.lease, W1, clock.now_ms())
            .unwrap();
        assert_eq!(t.counts().running, 1);
        clock.advance(60_000);
        assert!(
            t.expire(clock.now_ms()).is_empty(),
            "publishing is not held by the worker"
        );
        assert!(t.lease(W2, tok(), clock.now_ms()).is_none());
        assert!(t.unpublish(g.task, tok(), "x", FailKind::Task).is_err());
        // A failed publish ends the attempt like a failure report.
        assert_eq!(
            t.unpublish(g.task, g.lease, "store down", FailKind::Environment),
            Ok(FailOutcome::Requeued)
        );
        let g2 = t.lease(W2, tok(), clock.now_ms()).unwrap();
        t.begin_publish(g2.task, g2.lease, W2, clock.now_ms())
            .unwrap();
        t.complete(g2.task, g2.lease, W2, clock.now_ms()).unwrap();
        assert_eq!(
            t.counts(),
            Counts {
                total: 1,
                pending: 0,
                running: 0,
                done: 1,
                quarantined: 0
            }
        );
    }

    #[test]
    fn a_task_that_keeps_failing_is_quarantined_and_the_rest_goes_on() {
        let clock = FakeClock::default();
        let mut tok = tokens();
        let mut t = table(2);
        for round in 1..=3 {
            let g = t.lease(W1, tok(), clock.now_ms()).unwrap();
            assert_eq!(g.task, TaskId(0));
            let out = t
                .fail(g.task, g.lease, W1, "boom", FailKind::Task, clock.now_ms())
                .unwrap();
            let want = if round < 3 {
                FailOutcome::Requeued
            } else {
                FailOutcome::Quarantined
            };
            assert_eq!(out, want);
        }
        let g = t.lease(W1, tok(), clock.now_ms()).unwrap();
        assert_eq!(
            g.task,
            TaskId(1),
            "the quarantined task is not leased again"
        );
        // A hand-back does not count as a failure, nor does a failure of the worker's machine
        // (disk full), however often it happens.
        t.fail(
            g.task,
            g.lease,
            W1,
            "shutdown",
            FailKind::HandedBack,
            clock.now_ms(),
        )
        .unwrap();
        for _ in 0..10 {
            let g = t.lease(W2, tok(), clock.now_ms()).unwrap();
            assert_eq!(g.task, TaskId(1));
            let out = t
                .fail(
                    g.task,
                    g.lease,
                    W2,
                    "no space left",
                    FailKind::Environment,
                    clock.now_ms(),
                )
                .unwrap();
            assert_eq!(out, FailOutcome::Requeued);
        }
        assert_eq!(t.get(TaskId(1)).unwrap().failures, 0);
        let g = t.lease(W2, tok(), clock.now_ms()).unwrap();
        t.complete(g.task, g.lease, W2, clock.now_ms()).unwrap();
        assert!(t.settled());
        let c = t.counts();
        assert_eq!((c.total, c.done, c.running, c.quarantined), (2, 1, 0, 1));
        // Expiry counts too: a worker that dies on a task every time gets it quarantined.
        let mut t = table(1);
        for _ in 0..3 {
            assert!(t.lease(W1, tok(), clock.now_ms()).is_some());
            clock.advance(1001);
        }
        t.expire(clock.now_ms());
        assert!(matches!(
            t.get(TaskId(0)).unwrap().state,
            TaskState::Quarantined { .. }
        ));
        assert_eq!(t.counts().quarantined, 1);
    }

    #[test]
    fn cancel_stops_leasing_and_refuses_completions() {
        let clock = FakeClock::default();
        let mut tok = tokens();
        let mut t = table(3);
        let g = t.lease(W1, tok(), clock.now_ms()).unwrap();
        t.cancel();
        assert!(t.lease(W2, tok(), clock.now_ms()).is_none());
        assert!(!t.has_pending());
        assert_eq!(
            t.complete(g.task, g.lease, W1, clock.now_ms()),
            Err(Refusal::Cancelled)
        );
        assert!(t.heartbeat(g.task, g.lease, W1, clock.now_ms()).is_err());
    }

    #[test]
    fn a_huge_lease_length_does_not_wrap_the_deadline() {
        let mut t = TaskTable::new(u64::MAX, 3);
        t.insert(TaskId(0), TaskState::Pending, 0);
        let g = t.lease(W1, LeaseId(7), 5).unwrap();
        assert_eq!(g.deadline_ms, u64::MAX);
        assert!(t.expire(1_000_000).is_empty());
    }
}
