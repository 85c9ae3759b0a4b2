//! The coordinator's state behind the service: jobs, registered workers, the state store,
//! admission limits, cross-job scheduling and metrics. Every method is synchronous plain code
//! over memory and the SQLite state (no output I/O: that leaves as [`Effect`]s, collected in
//! [`Coordinator::take_effects`] and fed back through [`Coordinator::apply`]); the gRPC layer
//! holds it behind a mutex and only translates.

mod admission;
mod lease;
mod registry;
mod status;
pub mod views;

use admission::{install, readmit};

use crate::states::StoredJobState;
use farm_rpc::view::{JobStateName, StatusView};
use std::collections::{BTreeMap, HashMap};
use std::path::Path;
use std::sync::Arc;

use farm_dataset::Location;
use farm_schemas::pb::PROTOCOL_VERSION;
use tracing::{info, warn};

use crate::clock::Clock;
use crate::effects::{self, Done, Effect, PublishShard};
use crate::error::{CoordError, Result};
use crate::ids::{random_u64, JobId};
use crate::job::{Job, JobState};
use crate::metrics::{JobGauges, Metrics};
use crate::output::check_output;
use crate::roots::AllowedRoots;
use crate::schedule;
use crate::state_db::{JobRow, JobRowsOf, Store};
use crate::tasks::{FailKind, FailOutcome, Grant, LeaseId, Refusal, TaskId, WorkerId};
use farm_plan::task_doc::{TaskDoc, TaskResult};
use farm_plan::ResolvedSpec;

/// Coordinator-side admission limits (on top of the per-field bounds of [`farm_plan::JobSpec::resolve`]).
#[derive(Debug, Clone)]
pub struct Limits {
    /// Most scenes one job may ask for.
    pub max_scenes_per_job: u64,
    /// Most jobs running at once.
    pub max_running_jobs: usize,
    /// Most registered workers (those silent for [`WORKER_FORGET_MS`] are forgotten).
    pub max_workers: usize,
    /// Memory the running jobs may hold together, by [`Job::memory_estimate`] (bytes).
    pub memory_budget: u64,
    /// Longest one attempt may hold a lease, heartbeats or not (ms).
    pub max_attempt_ms: u64,
    /// Most leases one worker holds at once (0: twice the threads it registered with).
    pub max_leases_per_worker: u32,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            // Far above the thesis preset's 6 000 scenes, and what the default memory budget
            // holds (docs/benchmarks.md, "Coordinator memory"); an operator who needs more
            // raises it (`--max-scenes-per-job`).
            max_scenes_per_job: DEFAULT_MAX_SCENES_PER_JOB,
            max_running_jobs: 32,
            max_workers: 10_000,
            memory_budget: DEFAULT_MEMORY_BUDGET_MIB << 20,
            // Six hours: a label task of the thesis preset takes seconds, a 4 GiB shard
            // minutes; an attempt still running after this is stuck, not slow.
            max_attempt_ms: 6 * 3600 * 1000,
            max_leases_per_worker: 0,
        }
    }
}

/// Default of `--max-scenes-per-job`.
pub const DEFAULT_MAX_SCENES_PER_JOB: u64 = 10_000_000;

/// Default of `--memory-budget-mib`: leaves a 2 GiB pod half a gigabyte for the process itself,
/// its SQLite cache and the requests in flight.
pub const DEFAULT_MEMORY_BUDGET_MIB: u64 = 1536;

/// A worker not heard from for this long that holds no lease is forgotten: a live worker calls
/// at least every long-poll (at most 30 s), so only dead or idle registrations go.
pub const WORKER_FORGET_MS: u64 = 60 * 1000;

/// Registrations admitted at once after a quiet spell, and per second after that: a fleet of
/// hundreds starting together gets in within seconds, and a token holder registering in a
/// loop cannot fill the worker table (idle ones are forgotten after [`WORKER_FORGET_MS`]).
pub const REGISTER_BURST: f64 = 256.0;
/// See [`REGISTER_BURST`].
pub const REGISTER_PER_S: f64 = 64.0;

/// Jobs that are over listed by `farm status` (the most recent).
pub const MAX_LISTED_OVER: usize = 1000;

/// A registered worker.
#[derive(Debug, Clone)]
pub struct WorkerInfo {
    /// Its name.
    pub name: String,
    /// Threads it runs tasks on.
    pub threads: u32,
    /// Last request.
    pub last_seen_ms: u64,
    /// When it registered.
    pub registered_ms: u64,
    /// Tasks it completed (label results committed, shards published).
    pub completed: u64,
    /// Its last lease: job, task, when.
    pub last_lease: Option<(JobId, TaskId, u64)>,
}

/// A granted lease with its document.
#[derive(Debug, Clone)]
pub struct LeaseOut {
    /// The job.
    pub job: JobId,
    /// The grant.
    pub grant: Grant,
    /// Phase 1 (label) or phase 2 (shard).
    pub is_label: bool,
    /// The task document.
    pub doc: TaskDoc,
}

/// What a completion became.
#[derive(Debug)]
pub enum Completion {
    /// Committed (a label result).
    Committed,
    /// Refused, with the reason told to the worker.
    Refused(String),
    /// A shard to publish outside the lock; then [`Coordinator::apply`].
    Publish(Box<PublishShard>),
}

/// What a submission needs before it can be committed.
#[derive(Debug)]
pub enum Admission {
    /// An unfinished job for the same output, resumed.
    Resume(JobId),
    /// A new job: check the output and build it outside the lock, then
    /// [`Coordinator::commit_submit`].
    New(Box<ResolvedSpec>),
}

/// The coordinator.
#[derive(Debug)]
pub struct Coordinator {
    store: Store,
    clock: Arc<dyn Clock>,
    generation: u64,
    jobs: BTreeMap<JobId, Job>,
    /// Jobs that are over: their last status only. A finished job's tables and label records
    /// are dropped, so a coordinator that runs for months holds only its running jobs.
    finished: BTreeMap<JobId, StatusView>,
    workers: HashMap<WorkerId, WorkerInfo>,
    /// Registration token bucket: tokens left, and when it was last refilled (ms).
    register_bucket: (f64, u64),
    limits: Limits,
    roots: AllowedRoots,
    effects: Vec<Effect>,
    vtime: u64,
    gauges: BTreeMap<JobId, JobGauges>,
    /// Metrics, shared with the `/metrics` endpoint.
    pub metrics: Arc<Metrics>,
    /// Heartbeat interval told to workers (ms).
    pub heartbeat_ms: u64,
}

impl Coordinator {
    /// Opens the state in `state_dir`, bumps the generation, and resumes every unfinished job;
    /// a job that can no longer be built is marked failed with the reason, and the others go on.
    pub fn open(
        state_dir: &Path,
        clock: Arc<dyn Clock>,
        limits: Limits,
        roots: AllowedRoots,
    ) -> Result<Self> {
        let store = Store::open(state_dir)?;
        let generation = store.bump_generation()?;
        let now = clock.now_ms();
        let metrics = Arc::new(Metrics::new());
        metrics.generation.set(generation as i64);
        let mut jobs = BTreeMap::new();
        let mut finished = BTreeMap::new();
        let mut committed = 0u64;
        for row in store.jobs()? {
            let id = JobId(row.id);
            if let StoredJobState::Over(state) = row.state {
                finished.insert(id, Self::history_view(&row, state));
                continue;
            }
            let built = ResolvedSpec::from_stored(&format!("job {}", row.id), &row.spec_toml)
                .map_err(CoordError::from)
                .and_then(|spec| {
                    // Admitted under the limits and roots of an earlier start: checked again
                    // against today's, so narrowing them takes effect for old jobs too.
                    readmit(&spec, &limits, &roots, committed)?;
                    let rows = JobRowsOf {
                        store: &store,
                        job: row.id,
                    };
                    Job::build(spec, row.priority, &rows, now)
                });
            match built {
                Ok(mut job) => {
                    committed += Job::memory_estimate(&job.spec);
                    install(&mut job, id, &limits, &roots, 0);
                    info!(job = row.id, state = job.state.name(), "resumed job");
                    jobs.insert(id, job);
                }
                Err(e) => {
                    let error = format!("cannot be resumed: {e}");
                    metrics.refuse("restart", "readmission");
                    warn!(job = row.id, %error, "job failed at start-up");
                    store.set_job_state(
                        row.id,
                        StoredJobState::Over(JobStateName::Failed),
                        &error,
                    )?;
                    finished.insert(
                        id,
                        Self::history_view(&JobRow { error, ..row }, JobStateName::Failed),
                    );
                }
            }
        }
        let mut c = Coordinator {
            store,
            clock,
            generation,
            jobs,
            finished,
            workers: HashMap::new(),
            register_bucket: (REGISTER_BURST, now),
            limits,
            roots,
            effects: Vec::new(),
            vtime: 0,
            gauges: BTreeMap::new(),
            metrics,
            heartbeat_ms: 1000,
        };
        let ids: Vec<JobId> = c.jobs.keys().copied().collect();
        for id in ids {
            c.advance(id)?;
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

    /// The effects the state machine asked for since the last call: run each with
    /// [`effects::run`] outside the lock and hand the result to [`Coordinator::apply`].
    pub fn take_effects(&mut self) -> Vec<Effect> {
        std::mem::take(&mut self.effects)
    }

    /// Runs every pending effect here, holding `self` (for single-threaded callers: tests,
    /// benchmarks; the server runs them outside its lock instead).
    pub fn run_effects_inline(&mut self) -> Result<()> {
        loop {
            let pending = self.take_effects();
            if pending.is_empty() {
                return Ok(());
            }
            for e in pending {
                self.apply(effects::run(e))?;
            }
        }
    }

    fn running_jobs(&self) -> usize {
        self.jobs
            .values()
            .filter(|j| !j.state.is_terminal())
            .count()
    }

    /// Where jobs may write. Admitting an output reads the file system (symbolic links are
    /// followed), so callers clone this and call [`AllowedRoots::admit`] without the lock.
    pub fn roots(&self) -> &AllowedRoots {
        &self.roots
    }

    /// The clock, for building jobs outside the lock.
    pub fn now_ms(&self) -> u64 {
        self.now()
    }

    fn running(&mut self, id: JobId, rpc: &str) -> std::result::Result<&mut Job, String> {
        match self.jobs.get_mut(&id) {
            Some(j) if !j.state.is_terminal() => Ok(j),
            Some(j) => {
                self.metrics.refuse(rpc, "job_over");
                Err(format!("job {id} is {}", j.state.name()))
            }
            None if self.finished.contains_key(&id) => {
                self.metrics.refuse(rpc, "job_over");
                Err(format!("job {id} is over"))
            }
            None => {
                self.metrics.refuse(rpc, "unknown_job");
                Err(format!("no running job {id}"))
            }
        }
    }

    /// Records a terminal state change.
    fn persist_state(&mut self, id: JobId) -> Result<()> {
        let Some(job) = self.jobs.get(&id) else {
            return Ok(());
        };
        let counts = job.table.counts();
        let kind = job.state.kind();
        let error = match &job.state {
            JobState::Failed(e) => e.clone(),
            _ => String::new(),
        };
        if !kind.is_terminal() {
            self.set_gauges(id, counts);
            return Ok(());
        }
        self.gauges.remove(&id);
        self.metrics.forget_job(id);
        self.store
            .set_job_state(id.0, StoredJobState::Over(kind), &error)?;
        if let Some(job) = self.jobs.remove(&id) {
            let view = self.view(&job, self.now(), 0);
            self.finished.insert(id, view);
        }
        self.metrics.running_jobs.set(self.running_jobs() as i64);
        Ok(())
    }

    /// Cancels a job; the others are untouched.
    pub fn cancel(&mut self, id: JobId) -> Result<bool> {
        if self.finished.contains_key(&id) {
            return Ok(false);
        }
        let job = self
            .jobs
            .get_mut(&id)
            .ok_or_else(|| CoordError::request("job_id", format!("unknown job {id}")))?;
        if job.state.is_terminal() {
            return Ok(false);
        }
        job.table.cancel();
        job.state = JobState::Cancelled;
        self.persist_state(id)?;
        info!(job = id.0, "job cancelled");
        Ok(true)
    }
}
