//! Leasing, expiry and completion: a worker's lease from the scheduler's pick, heartbeats,
//! completions and failures checked against the lease they name, results applied, expired
//! leases requeued, and a job advanced from phase to phase.

use super::*;

impl Coordinator {
    /// Expires leases past `now` in every running job, counting and committing each (the one
    /// place expiries are recorded: `TaskTable::lease` given the same `now` finds none left).
    pub(super) fn expire_at(&mut self, now: u64) -> Result<()> {
        let ids: Vec<JobId> = self.jobs.keys().copied().collect();
        for id in ids {
            let expired = match self.jobs.get_mut(&id) {
                Some(j) if !j.state.is_terminal() => j.table.expire(now),
                _ => continue,
            };
            for (task, outcome) in expired {
                self.metrics.expired.inc();
                warn!(job = id.0, task = task.0, "lease expired");
                self.after_failure(id, task, outcome)?;
            }
        }
        Ok(())
    }

    /// The periodic step: expire overdue leases, move on any job whose phase is settled (a
    /// phase whose last commit hit an error advances once the error clears), retry final
    /// files after a failure, forget long-silent workers.
    pub fn tick(&mut self) -> Result<()> {
        let now = self.now();
        self.expire_at(now)?;
        let ids: Vec<JobId> = self
            .jobs
            .iter()
            .filter(|(_, j)| !j.state.is_terminal())
            .map(|(id, _)| *id)
            .collect();
        for id in ids {
            self.advance(id)?;
        }
        self.forget_idle_workers(now);
        self.metrics.running_jobs.set(self.running_jobs() as i64);
        Ok(())
    }

    pub(super) fn after_failure(
        &mut self,
        job: JobId,
        task: TaskId,
        outcome: FailOutcome,
    ) -> Result<()> {
        if outcome == FailOutcome::Quarantined {
            self.metrics.quarantined.inc();
            warn!(job = job.0, task = task.0, "task quarantined");
        }
        let row = self.jobs.get(&job).and_then(|j| j.quarantine_row(task));
        if let Some(row) = row {
            self.store.put_task(job.0, &row)?;
        }
        self.advance(job)
    }

    pub(super) fn advance(&mut self, id: JobId) -> Result<()> {
        let now = self.now();
        let Some(job) = self.jobs.get_mut(&id) else {
            return Ok(());
        };
        if job.state.is_terminal() {
            return Ok(());
        }
        match job.advance(now, self.store.path()) {
            Ok(Some(e)) => self.effects.push(e),
            Ok(None) => {}
            Err(e) => {
                warn!(job = id.0, error = %e, "job failed");
                job.state = JobState::Failed(e.to_string());
            }
        }
        self.persist_state(id)
    }

    /// Leases a task: of the running job with work whose fair share is least used (stride
    /// scheduling over `priority`; ties to the oldest job).
    pub fn lease(&mut self, worker: WorkerId) -> Result<Option<LeaseOut>> {
        self.seen(worker, "lease")?;
        // One clock reading for expiry and leasing, so every expiry is counted and committed
        // here; advancing settled phases is the ticker's job, off the lease path.
        let now = self.now();
        self.expire_at(now)?;
        let threads = self.workers.get(&worker).map_or(1, |w| w.threads.max(1));
        let cap = match self.limits.max_leases_per_worker {
            0 => threads.saturating_mul(2),
            n => n,
        };
        let held = self.held_by(worker);
        if held >= cap {
            self.metrics.refuse("lease", "lease_cap");
            return Err(CoordError::Busy(format!(
                "worker {:016x} holds {held} leases, the cap is {cap} (--max-leases-per-worker; default twice its threads): finish or hand one back first",
                worker.0
            )));
        }
        let vt = self.vtime;
        let candidates = self.jobs.values().filter_map(|j| {
            (matches!(j.state, JobState::Labelling | JobState::Rendering) && j.table.has_pending())
                .then_some(schedule::Candidate {
                    job: j.id,
                    pass: j.pass,
                })
        });
        let Some(id) = schedule::pick(candidates, vt) else {
            return Ok(None);
        };
        let token = LeaseId(random_u64()?);
        let Some(job) = self.jobs.get_mut(&id) else {
            return Ok(None);
        };
        let Some(grant) = job.table.lease(worker, token, now) else {
            return Ok(None);
        };
        (job.pass, self.vtime) = schedule::charge(job.pass, job.priority, vt);
        let rows = JobRowsOf {
            store: &self.store,
            job: id.0,
        };
        let (is_label, doc) = job.document(grant.task, grant.lease, &rows)?;
        if let Some(w) = self.workers.get_mut(&worker) {
            w.last_lease = Some((id, grant.task, now));
        }
        self.metrics.leases.inc();
        let counts = job.table.counts();
        self.set_gauges(id, counts);
        Ok(Some(LeaseOut {
            job: id,
            grant,
            is_label,
            doc,
        }))
    }

    pub(super) fn set_gauges(&mut self, id: JobId, counts: crate::tasks::Counts) {
        let metrics = &self.metrics;
        self.gauges
            .entry(id)
            .or_insert_with(|| metrics.job_gauges(id))
            .set(counts);
    }

    pub(super) fn refused(&self, rpc: &str, job: JobId, task: TaskId, r: &Refusal) -> String {
        self.metrics.refuse(rpc, r.reason());
        if rpc == "complete" || rpc == "publish" {
            warn!(rpc, job = job.0, task = task.0, reason = %r, "completion refused");
        } else if !matches!(r, Refusal::Stale { .. }) {
            // A stale heartbeat or failure is a lost lease, told to the worker; anything else
            // (another worker's lease, a cancelled job) is worth a line.
            warn!(rpc, job = job.0, task = task.0, reason = %r, "lease request refused");
        }
        r.to_string()
    }

    /// Extends a lease; `Ok(None)` tells the worker to stop.
    pub fn heartbeat(
        &mut self,
        worker: WorkerId,
        job: JobId,
        task: TaskId,
        lease: LeaseId,
    ) -> Result<Option<u64>> {
        self.seen(worker, "heartbeat")?;
        let now = self.now();
        let j = match self.running(job, "heartbeat") {
            Ok(j) => j,
            Err(_) => return Ok(None),
        };
        match j.table.heartbeat(task, lease, worker, now) {
            Ok(d) => Ok(Some(d)),
            Err(r) => {
                self.refused("heartbeat", job, task, &r);
                Ok(None)
            }
        }
    }

    /// A completion: fenced (job, task, lease and holder), validated, and either committed
    /// (a label result) or handed out as a shard publication to run outside the lock.
    pub fn complete(
        &mut self,
        worker: WorkerId,
        job: JobId,
        task: TaskId,
        lease: LeaseId,
        result: std::result::Result<TaskResult, CoordError>,
    ) -> Result<Completion> {
        self.seen(worker, "complete")?;
        let now = self.now();
        let j = match self.running(job, "complete") {
            Ok(j) => j,
            Err(reason) => return Ok(Completion::Refused(reason)),
        };
        if let Err(r) = j.table.check(task, lease, worker, now) {
            return Ok(Completion::Refused(self.refused("complete", job, task, &r)));
        }
        // Fenced first: a result that does not decode is this attempt's failure, and only the
        // lease holder's attempt can fail.
        let result = match result {
            Ok(r) => r,
            Err(e) => return self.bad_result(job, task, lease, worker, e, now),
        };
        if j.is_shard_task(task) {
            let TaskResult::Shard(result) = result else {
                let e = CoordError::request("result", "a label result for a shard task");
                return self.bad_result(job, task, lease, worker, e, now);
            };
            return match j.publish_effect(task, lease, worker, &result) {
                Ok(p) => {
                    // Checked just above, under the same lock: cannot be refused.
                    let _ = j.table.begin_publish(task, lease, worker, now);
                    Ok(Completion::Publish(Box::new(p)))
                }
                Err(e) => self.bad_result(job, task, lease, worker, e, now),
            };
        }
        let row = match j.accept_label(task, result) {
            Ok(row) => row,
            Err(e) => return self.bad_result(job, task, lease, worker, e, now),
        };
        if let Err(r) = j.table.complete(task, lease, worker, now) {
            return Ok(Completion::Refused(self.refused("complete", job, task, &r)));
        }
        self.store.put_task(job.0, &row)?;
        self.metrics.completed.inc();
        self.credit(worker);
        self.advance(job)?;
        Ok(Completion::Committed)
    }

    /// A result that does not check out counts as a failure of the attempt.
    pub(super) fn bad_result(
        &mut self,
        job: JobId,
        task: TaskId,
        lease: LeaseId,
        worker: WorkerId,
        e: CoordError,
        now: u64,
    ) -> Result<Completion> {
        warn!(job = job.0, task = task.0, error = %e, "result refused");
        self.metrics.refuse("complete", "bad_result");
        let outcome = self
            .jobs
            .get_mut(&job)
            .and_then(|j| {
                j.table
                    .fail(task, lease, worker, &e.to_string(), FailKind::Task, now)
                    .ok()
            })
            .unwrap_or(FailOutcome::Requeued);
        self.metrics.failures.inc();
        self.after_failure(job, task, outcome)?;
        Ok(Completion::Refused(e.to_string()))
    }

    /// Feeds an effect's result back. For a publication, `Ok(None)`: committed; `Ok(Some(r))`:
    /// refused for reason `r` (told to the worker).
    pub fn apply(&mut self, done: Done) -> Result<Option<String>> {
        let now = self.now();
        match done {
            Done::Published { effect, outcome } => {
                let (job, task, lease, worker) =
                    (effect.job, effect.task, effect.lease, effect.worker);
                let metrics = self.metrics.clone();
                let j = match self.running(job, "publish") {
                    Ok(j) => j,
                    Err(reason) => return Ok(Some(reason)),
                };
                match outcome {
                    Ok(entry) => {
                        if let Err(r) = j.table.complete(task, lease, worker, now) {
                            return Ok(Some(self.refused("publish", job, task, &r)));
                        }
                        let row = j.shard_published(task, entry)?;
                        self.store.put_task(job.0, &row)?;
                        self.metrics.completed.inc();
                        self.credit(worker);
                        self.advance(job)?;
                        Ok(None)
                    }
                    Err(e) => {
                        let kind = if effects::is_environmental(&e) {
                            metrics.environment_failures.inc();
                            FailKind::Environment
                        } else {
                            metrics.refuse("complete", "bad_result");
                            metrics.failures.inc();
                            FailKind::Task
                        };
                        warn!(job = job.0, task = task.0, error = %e, "shard refused");
                        let outcome = j
                            .table
                            .unpublish(task, lease, &e.to_string(), kind)
                            .unwrap_or(FailOutcome::Requeued);
                        self.after_failure(job, task, outcome)?;
                        Ok(Some(e.to_string()))
                    }
                }
            }
            Done::Finalized { job, outcome } => {
                let Some(j) = self.jobs.get_mut(&job) else {
                    return Ok(None);
                };
                if j.state.is_terminal() {
                    return Ok(None);
                }
                match outcome {
                    Ok(manifest) => {
                        j.finalized(&manifest);
                        info!(job = job.0, state = j.state.name(), "job over");
                    }
                    Err(e) => {
                        warn!(job = job.0, error = %e, "writing the final files failed; retrying");
                        j.finalize_failed(&e, now);
                    }
                }
                self.persist_state(job)?;
                Ok(None)
            }
        }
    }

    /// A failure report or a hand-back.
    pub fn fail(
        &mut self,
        worker: WorkerId,
        job: JobId,
        task: TaskId,
        lease: LeaseId,
        error: &str,
        kind: FailKind,
    ) -> Result<()> {
        self.seen(worker, "fail")?;
        let now = self.now();
        let j = match self.running(job, "fail") {
            Ok(j) => j,
            Err(_) => return Ok(()),
        };
        let outcome = match j.table.fail(task, lease, worker, error, kind, now) {
            Ok(o) => o,
            Err(r) => {
                self.refused("fail", job, task, &r);
                return Ok(());
            }
        };
        match kind {
            FailKind::HandedBack => {
                self.metrics.handed_back.inc();
                info!(job = job.0, task = task.0, "lease handed back");
            }
            FailKind::Environment => {
                self.metrics.environment_failures.inc();
                warn!(
                    job = job.0,
                    task = task.0,
                    error,
                    "worker environment failed; task retried without counting"
                );
            }
            FailKind::Task => {
                self.metrics.failures.inc();
                warn!(job = job.0, task = task.0, error, "task failed");
            }
        }
        self.after_failure(job, task, outcome)
    }
}
