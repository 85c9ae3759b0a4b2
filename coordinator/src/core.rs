//! The coordinator's state behind the service: jobs, registered workers, the state store and
//! the counters metrics report. Every method is synchronous plain code taking the clock's
//! `now`; the gRPC layer holds it behind a mutex and only translates.

use std::collections::BTreeMap;
use std::path::Path;

use farm_dataset::{Location, Store as DataStore};
use std::sync::Arc;

use farm_schemas::pb::PROTOCOL_VERSION;
use tracing::{info, warn};

use crate::clock::Clock;
use crate::error::{CoordError, Result};
use crate::job::{Job, JobState, PhaseView, ShardDigest};
use crate::spec::JobSpec;
use crate::store::Store;
use crate::tasks::{FailKind, FailOutcome, Grant, LeaseId, Refusal, TaskId, WorkerId};

/// Counters for `/metrics`.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Counters {
    /// Leases granted.
    pub leases: u64,
    /// Completions committed.
    pub completed: u64,
    /// Completions refused (stale lease, bad result).
    pub refused: u64,
    /// Failures reported by workers.
    pub failures: u64,
    /// Leases handed back on shutdown.
    pub handed_back: u64,
    /// Failures of a worker's machine (disk full, read-only, I/O error), not counted.
    pub environment_failures: u64,
    /// Leases that expired.
    pub expired: u64,
    /// Tasks quarantined.
    pub quarantined: u64,
    /// Workers registered.
    pub registered: u64,
    /// Registrations refused (protocol version).
    pub refused_registrations: u64,
}

/// A registered worker.
#[derive(Debug, Clone)]
pub struct WorkerInfo {
    /// Its name.
    pub name: String,
    /// Threads it runs tasks on.
    pub threads: u32,
    /// Last request.
    pub last_seen_ms: u64,
}

/// A granted lease with its document.
#[derive(Debug, Clone)]
pub struct LeaseOut {
    /// The job.
    pub job: u64,
    /// The grant.
    pub grant: Grant,
    /// Phase 1 (label) or phase 2 (shard).
    pub is_label: bool,
    /// The JSON task document.
    pub payload: Vec<u8>,
}

/// A job's status.
#[derive(Debug, Clone)]
pub struct StatusView {
    /// The job.
    pub job: u64,
    /// Its state name.
    pub state: String,
    /// Failure message.
    pub error: String,
    /// Per phase.
    pub phases: Vec<PhaseView>,
    /// Workers seen recently.
    pub workers: u32,
    /// Output root.
    pub out: String,
    /// Per-split summary (finished jobs).
    pub summary_json: String,
}

/// The coordinator.
#[derive(Debug)]
pub struct Coordinator {
    store: Store,
    clock: Arc<dyn Clock>,
    generation: u64,
    jobs: BTreeMap<u64, Job>,
    workers: BTreeMap<WorkerId, WorkerInfo>,
    next_worker: u64,
    /// Counters.
    pub counters: Counters,
    /// Heartbeat interval told to workers (ms).
    pub heartbeat_ms: u64,
}

/// Two spellings of one local directory are one output; object locations compare as written.
fn canonical(out: &Location) -> Location {
    match out {
        Location::Local(p) => {
            Location::Local(std::fs::canonicalize(p).unwrap_or_else(|_| p.clone()))
        }
        other => other.clone(),
    }
}

impl Coordinator {
    /// Opens the state in `state_dir`, bumps the generation, and resumes every unfinished job.
    pub fn open(state_dir: &Path, clock: Arc<dyn Clock>) -> Result<Self> {
        let store = Store::open(state_dir)?;
        let generation = store.bump_generation()?;
        let now = clock.now_ms();
        let mut jobs = BTreeMap::new();
        for row in store.jobs()? {
            if row.state != "running" {
                continue;
            }
            let spec = JobSpec::parse(&format!("job {}", row.id), &row.spec_toml)?;
            let rows = store.tasks(row.id)?;
            let committed = rows.iter().filter(|r| r.state == "done").count();
            let job = Job::new(row.id, spec, generation, &rows, now)?;
            info!(
                job = row.id,
                committed,
                state = job.state.name(),
                "resumed job"
            );
            jobs.insert(row.id, job);
        }
        let mut c = Coordinator {
            store,
            clock,
            generation,
            jobs,
            workers: BTreeMap::new(),
            next_worker: generation << 32,
            counters: Counters::default(),
            heartbeat_ms: 1000,
        };
        let ids: Vec<u64> = c.jobs.keys().copied().collect();
        for id in ids {
            c.persist_state(id)?;
        }
        Ok(c)
    }

    /// The restart count.
    pub fn generation(&self) -> u64 {
        self.generation
    }

    fn now(&self) -> u64 {
        self.clock.now_ms()
    }

    /// Registers a worker, checking its protocol version.
    pub fn register(&mut self, version: u32, name: &str, threads: u32) -> Result<WorkerId> {
        if version != PROTOCOL_VERSION {
            self.counters.refused_registrations += 1;
            return Err(CoordError::request(
                "protocol_version",
                format!(
                    "worker speaks protocol {version}, this coordinator speaks {PROTOCOL_VERSION}: run the same farm version on both"
                ),
            ));
        }
        if name.len() > 256 || threads > 4096 {
            return Err(CoordError::request(
                "name",
                "expected a name of at most 256 bytes and at most 4096 threads",
            ));
        }
        self.next_worker += 1;
        let id = WorkerId(self.next_worker);
        self.workers.insert(
            id,
            WorkerInfo {
                name: name.into(),
                threads,
                last_seen_ms: self.now(),
            },
        );
        self.counters.registered += 1;
        info!(worker = id.0, name, threads, "worker registered");
        Ok(id)
    }

    fn seen(&mut self, worker: WorkerId) -> Result<()> {
        let now = self.now();
        match self.workers.get_mut(&worker) {
            Some(w) => {
                w.last_seen_ms = now;
                Ok(())
            }
            None => Err(CoordError::request(
                "worker_id",
                format!(
                    "unknown worker {} (register first; the coordinator may have restarted)",
                    worker.0
                ),
            )),
        }
    }

    /// Submits a job; with `resume`, an unfinished job for the same output continues instead.
    pub fn submit(&mut self, spec: JobSpec, resume: bool) -> Result<(u64, bool)> {
        let out = canonical(&spec.out);
        if let Some(job) = self
            .jobs
            .values()
            .find(|j| canonical(&j.spec.out) == out && !j.state.is_terminal())
        {
            if resume {
                return Ok((job.id, true));
            }
            return Err(CoordError::Spec {
                path: "<request>".into(),
                field: "out".into(),
                message: format!(
                    "{} has an unfinished job (job {}); resume it instead",
                    spec.out, job.id
                ),
            });
        }
        spec.check_output()?;
        let toml = spec.to_toml()?;
        let id = self.store.insert_job(&toml, &spec.out.to_string())?;
        let job = Job::new(id, spec, self.generation, &[], self.now())?;
        info!(job = id, out = %job.spec.out, tasks = job.table.counts().0, "job submitted");
        self.jobs.insert(id, job);
        self.persist_state(id)?;
        Ok((id, false))
    }

    fn job_mut(&mut self, id: u64) -> Result<&mut Job> {
        self.jobs
            .get_mut(&id)
            .ok_or_else(|| CoordError::request("job_id", format!("unknown job {id}")))
    }

    /// Records a terminal state change.
    fn persist_state(&mut self, id: u64) -> Result<()> {
        let Some(job) = self.jobs.get(&id) else {
            return Ok(());
        };
        let (state, error) = match &job.state {
            JobState::Finished => ("finished", String::new()),
            JobState::Failed(e) => ("failed", e.clone()),
            JobState::Cancelled => ("cancelled", String::new()),
            _ => return Ok(()),
        };
        self.store.set_job_state(id, state, &error)
    }

    /// Expires leases past `now` in every running job, counting and committing each (the one
    /// place expiries are recorded: `TaskTable::lease` given the same `now` finds none left).
    fn expire_at(&mut self, now: u64) -> Result<()> {
        let ids: Vec<u64> = self.jobs.keys().copied().collect();
        for id in ids {
            let expired = match self.jobs.get_mut(&id) {
                Some(j) if !j.state.is_terminal() => j.table.expire(now),
                _ => continue,
            };
            for (task, outcome) in expired {
                self.counters.expired += 1;
                warn!(job = id, task = task.0, "lease expired");
                self.after_failure(id, task, outcome)?;
            }
        }
        Ok(())
    }

    /// The periodic step: expire overdue leases, and move on any job whose phase is settled —
    /// a phase whose last commit hit an error (say, a full state disk) advances once the error
    /// clears instead of waiting for a completion that never comes.
    pub fn tick(&mut self) -> Result<()> {
        let now = self.now();
        self.expire_at(now)?;
        let ids: Vec<u64> = self
            .jobs
            .iter()
            .filter(|(_, j)| !j.state.is_terminal())
            .map(|(id, _)| *id)
            .collect();
        for id in ids {
            self.advance(id)?;
        }
        Ok(())
    }

    fn after_failure(&mut self, job: u64, task: TaskId, outcome: FailOutcome) -> Result<()> {
        if outcome == FailOutcome::Quarantined {
            self.counters.quarantined += 1;
            warn!(job, task = task.0, "task quarantined");
        }
        let row = self.jobs.get(&job).and_then(|j| j.quarantine_row(task));
        if let Some(row) = row {
            self.store.put_task(job, &row)?;
        }
        self.advance(job)
    }

    fn advance(&mut self, id: u64) -> Result<()> {
        let now = self.now();
        let job = self.job_mut(id)?;
        if let Err(e) = job.advance(now) {
            warn!(job = id, error = %e, "job failed");
            job.state = JobState::Failed(e.to_string());
        }
        self.persist_state(id)
    }

    /// Leases the next task of the oldest running job.
    pub fn lease(&mut self, worker: WorkerId) -> Result<Option<LeaseOut>> {
        self.seen(worker)?;
        // One clock reading for expiry and leasing, so every expiry is counted and committed
        // here; advancing settled phases is the ticker's job, off the lease path.
        let now = self.now();
        self.expire_at(now)?;
        for job in self.jobs.values_mut() {
            if job.state.is_terminal() {
                continue;
            }
            if let Some(grant) = job.table.lease(worker, now) {
                let (is_label, payload) = job.payload(grant.task, grant.lease)?;
                self.counters.leases += 1;
                return Ok(Some(LeaseOut {
                    job: job.id,
                    grant,
                    is_label,
                    payload,
                }));
            }
        }
        Ok(None)
    }

    fn find_task(&mut self, task: TaskId) -> Result<&mut Job> {
        self.jobs
            .values_mut()
            .find(|j| j.table.get(task).is_some() && !j.state.is_terminal())
            .ok_or_else(|| {
                CoordError::request("task_id", format!("no running job has task {}", task.0))
            })
    }

    /// Extends a lease; `Ok(None)` tells the worker to stop.
    pub fn heartbeat(
        &mut self,
        worker: WorkerId,
        task: TaskId,
        lease: LeaseId,
    ) -> Result<Option<u64>> {
        self.seen(worker)?;
        let now = self.now();
        let Ok(job) = self.find_task(task) else {
            return Ok(None);
        };
        Ok(job.table.heartbeat(task, lease, now).ok())
    }

    /// A completion: fenced, validated, published, committed. `Ok(Err(reason))` = refused.
    pub fn complete(
        &mut self,
        worker: WorkerId,
        task: TaskId,
        lease: LeaseId,
        result: &[u8],
    ) -> Result<std::result::Result<(), String>> {
        self.complete_with(worker, task, lease, result, None)
    }

    /// Where a shard attempt's file is, when `lease` is live: the caller may measure it
    /// ([`ShardDigest::of`]) without holding the coordinator, then call [`Self::complete_with`].
    pub fn shard_temp(&mut self, task: TaskId, lease: LeaseId) -> Option<(DataStore, String)> {
        let now = self.now();
        let job = self.find_task(task).ok()?;
        job.table.check(task, lease, now).ok()?;
        job.shard_temp(task, lease)
    }

    /// [`Self::complete`] with a shard's digest measured beforehand (checked here all the same:
    /// the lease is re-checked, and the digest must match the worker's report).
    pub fn complete_with(
        &mut self,
        worker: WorkerId,
        task: TaskId,
        lease: LeaseId,
        result: &[u8],
        digest: Option<ShardDigest>,
    ) -> Result<std::result::Result<(), String>> {
        self.seen(worker)?;
        let now = self.now();
        let job = match self.find_task(task) {
            Ok(j) => j,
            Err(e) => {
                self.counters.refused += 1;
                return Ok(Err(e.to_string()));
            }
        };
        if let Err(r) = job.table.check(task, lease, now) {
            self.counters.refused += 1;
            warn!(task = task.0, lease = lease.0, reason = %r, "completion refused");
            return Ok(Err(r.to_string()));
        }
        let job_id = job.id;
        match job.accept(task, lease, result, digest) {
            Ok(row) => {
                job.table
                    .complete(task, lease, now)
                    .map_err(|r: Refusal| CoordError::request("attempt", r.to_string()))?;
                self.store.put_task(job_id, &row)?;
                self.counters.completed += 1;
                self.advance(job_id)?;
                Ok(Ok(()))
            }
            Err(e) => {
                // A result that does not check out counts as a failure of the attempt.
                warn!(job = job_id, task = task.0, error = %e, "result refused");
                // The store failing under the coordinator says nothing about the task.
                let kind = match &e {
                    CoordError::Dataset(farm_dataset::DatasetError::Remote { .. }) => {
                        FailKind::Environment
                    }
                    _ => FailKind::Task,
                };
                let outcome = job
                    .table
                    .fail(task, lease, &e.to_string(), kind, now)
                    .unwrap_or(FailOutcome::Requeued);
                self.counters.refused += 1;
                if matches!(kind, FailKind::Environment) {
                    self.counters.environment_failures += 1;
                }
                self.after_failure(job_id, task, outcome)?;
                Ok(Err(e.to_string()))
            }
        }
    }

    /// A failure report or a hand-back.
    pub fn fail(
        &mut self,
        worker: WorkerId,
        task: TaskId,
        lease: LeaseId,
        error: &str,
        kind: FailKind,
    ) -> Result<()> {
        self.seen(worker)?;
        let now = self.now();
        let Ok(job) = self.find_task(task) else {
            return Ok(());
        };
        let job_id = job.id;
        let Ok(outcome) = job.table.fail(task, lease, error, kind, now) else {
            return Ok(()); // stale: nothing to do
        };
        match kind {
            FailKind::HandedBack => {
                self.counters.handed_back += 1;
                info!(job = job_id, task = task.0, "lease handed back");
            }
            FailKind::Environment => {
                self.counters.environment_failures += 1;
                warn!(
                    job = job_id,
                    task = task.0,
                    error,
                    "worker environment failed; task retried without counting"
                );
            }
            FailKind::Task => {
                self.counters.failures += 1;
                warn!(job = job_id, task = task.0, error, "task failed");
            }
        }
        self.after_failure(job_id, task, outcome)
    }

    /// Cancels a job.
    pub fn cancel(&mut self, id: u64) -> Result<bool> {
        let job = self.job_mut(id)?;
        if job.state.is_terminal() {
            return Ok(false);
        }
        job.table.cancel();
        job.state = JobState::Cancelled;
        self.persist_state(id)?;
        info!(job = id, "job cancelled");
        Ok(true)
    }

    /// A job's status.
    pub fn status(&self, id: u64) -> Result<StatusView> {
        let job = self
            .jobs
            .get(&id)
            .ok_or_else(|| CoordError::request("job_id", format!("unknown job {id}")))?;
        let now = self.now();
        let fresh = 3 * self.heartbeat_ms.max(1000);
        Ok(StatusView {
            job: id,
            state: job.state.name().into(),
            error: match &job.state {
                JobState::Failed(e) => e.clone(),
                _ => String::new(),
            },
            phases: job.phases(now),
            workers: self
                .workers
                .values()
                .filter(|w| now.saturating_sub(w.last_seen_ms) <= fresh)
                .count() as u32,
            out: job.spec.out.to_string(),
            summary_json: job.summary_json(),
        })
    }

    /// Gauges for `/metrics`: (job, state, pending, leased, done, quarantined).
    pub fn gauges(&self) -> Vec<(u64, &'static str, u64, u64, u64, u64)> {
        self.jobs
            .values()
            .map(|j| {
                let (total, done, leased, q) = j.table.counts();
                (
                    j.id,
                    j.state.name(),
                    total - done - leased - q,
                    leased,
                    done,
                    q,
                )
            })
            .collect()
    }

    /// Workers registered.
    pub fn worker_count(&self) -> usize {
        self.workers.len()
    }
}
