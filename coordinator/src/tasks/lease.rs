//! A task's lease from grant to end: the grant, the checks a heartbeat, completion or failure
//! passes against the lease it names, publishing under its deadline, and the attempt's end.

use super::*;

impl TaskTable {
    /// Leases the first pending task to `worker` under the token `lease` (expiring overdue
    /// leases first).
    pub fn lease(&mut self, worker: WorkerId, lease: LeaseId, now_ms: u64) -> Option<Grant> {
        if self.cancelled {
            return None;
        }
        self.expire(now_ms);
        let id = self.first_pending()?;
        let deadline_ms = now_ms
            .saturating_add(self.lease_ms)
            .min(now_ms.saturating_add(self.attempt_cap_ms));
        let live = Live {
            worker,
            lease,
            deadline_ms,
            started_ms: now_ms,
        };
        self.set_state(id, Code::Leased, Some(live));
        // Leased tasks are never pending: the cursor may step past this one.
        if let Some((s, i)) = self.locate(id) {
            if (s, i) == self.cursor {
                self.cursor = (s, i + 1);
            }
        }
        Some(Grant {
            task: id,
            lease,
            deadline_ms,
        })
    }

    pub(super) fn live_of(&self, task: TaskId, code: Code) -> Option<Live> {
        (self.slot(task)?.code == code)
            .then(|| self.live.get(&task).copied())
            .flatten()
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
        self.slot(task).ok_or(Refusal::UnknownTask(task.0))?;
        match self.live_of(task, Code::Leased) {
            Some(l) if l.lease == lease && l.deadline_ms > now_ms => {
                if l.worker == worker {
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

    /// Extends a lease (never past the attempt cap); returns the new deadline.
    pub fn heartbeat(
        &mut self,
        task: TaskId,
        lease: LeaseId,
        worker: WorkerId,
        now_ms: u64,
    ) -> Result<u64, Refusal> {
        self.check(task, lease, worker, now_ms)?;
        let Some(mut l) = self.live.get(&task).copied() else {
            return Err(Refusal::Stale {
                task: task.0,
                given: lease.0,
            });
        };
        l.deadline_ms = now_ms
            .saturating_add(self.lease_ms)
            .min(l.started_ms.saturating_add(self.attempt_cap_ms));
        self.set_state(task, Code::Leased, Some(l));
        Ok(l.deadline_ms)
    }

    /// The worker reported success: the lease now runs on the publication deadline.
    pub fn begin_publish(
        &mut self,
        task: TaskId,
        lease: LeaseId,
        worker: WorkerId,
        now_ms: u64,
    ) -> Result<(), Refusal> {
        self.check(task, lease, worker, now_ms)?;
        let started_ms = self.live.get(&task).map_or(now_ms, |l| l.started_ms);
        let live = Live {
            worker,
            lease,
            deadline_ms: now_ms.saturating_add(self.publish_ms),
            started_ms,
        };
        self.set_state(task, Code::Publishing, Some(live));
        Ok(())
    }

    pub(super) fn check_publishing(&self, task: TaskId, lease: LeaseId) -> Result<(), Refusal> {
        self.slot(task).ok_or(Refusal::UnknownTask(task.0))?;
        match self.live_of(task, Code::Publishing) {
            Some(l) if l.lease == lease => Ok(()),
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
        self.set_state(task, Code::Done, None);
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

    pub(super) fn end_attempt(&mut self, task: TaskId, error: &str, kind: FailKind) -> FailOutcome {
        if kind != FailKind::Task {
            self.set_state(task, Code::Pending, None);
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
}
