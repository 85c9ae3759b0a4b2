//! The gRPC handlers: check the caller's role, decode, validate, delegate to [`Coordinator`],
//! map errors to `Status`. Output I/O (a shard's publication, a job's output check and build)
//! runs on the blocking pool with the state lock released.

use std::pin::Pin;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use tokio::sync::Notify;
use tokio_stream::Stream;
use tonic::{Request, Response, Status};

use farm_schemas::pb::rpc::{self, coordinator_server};

use crate::core::{Admission, Completion, Coordinator};
use crate::effects::{self, Effect};
use crate::error::CoordError;
use crate::ids::JobId;
use crate::job::Job;
use crate::metrics::Metrics;
use crate::output::check_output;
use crate::tasks::{FailKind, LeaseId, TaskId, WorkerId};
use farm_plan::JobSpec;

/// Longest long-poll a worker may ask for.
pub const MAX_WAIT_MS: u64 = 30_000;
/// Largest error text a worker may report.
pub const MAX_ERROR_BYTES: usize = 64 * 1024;

/// Who the caller is, by the bearer token it presented (set by the server's interceptor).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// Submit, cancel, status.
    Operator,
    /// Register, lease, heartbeat, complete, fail.
    Worker,
    /// No tokens configured (loopback development): everything.
    Any,
}

/// Runs the effects the state machine leaves in [`Coordinator::take_effects`] on the blocking
/// pool and feeds their results back.
#[derive(Debug, Clone)]
pub struct Executor {
    core: Arc<Mutex<Coordinator>>,
    notify: Arc<Notify>,
}

impl Executor {
    /// An executor over shared state.
    pub fn new(core: Arc<Mutex<Coordinator>>, notify: Arc<Notify>) -> Self {
        Executor { core, notify }
    }

    /// Starts every pending effect.
    pub fn spawn_pending(&self) {
        let pending = match self.core.lock() {
            Ok(mut c) => c.take_effects(),
            Err(_) => return,
        };
        self.spawn(pending);
    }

    /// Publishes an accepted shard on a task of its own, so the publication finishes and is
    /// applied even when the caller stops waiting (a worker's Complete that times out, a worker
    /// that dies): the handle answers whoever still waits. Returns the refusal, if any.
    pub fn publish(
        &self,
        p: crate::effects::PublishShard,
    ) -> tokio::task::JoinHandle<Result<Option<String>, CoordError>> {
        let me = self.clone();
        tokio::spawn(async move {
            let done = tokio::task::spawn_blocking(move || effects::run(Effect::PublishShard(p)))
                .await
                .map_err(|e| CoordError::Server(format!("publishing: {e}")))?;
            let refused = {
                let mut c = me
                    .core
                    .lock()
                    .map_err(|_| CoordError::Server("coordinator state poisoned".into()))?;
                let refused = c.apply(done)?;
                me.spawn(c.take_effects());
                refused
            };
            me.notify.notify_waiters();
            Ok(refused)
        })
    }

    /// Starts these effects (taken from the state under a lock the caller held anyway).
    pub fn spawn(&self, effects: Vec<Effect>) {
        for e in effects {
            let me = self.clone();
            tokio::spawn(async move {
                let Ok(done) = tokio::task::spawn_blocking(move || effects::run(e)).await else {
                    return;
                };
                if let Ok(mut c) = me.core.lock() {
                    if let Err(e) = c.apply(done) {
                        tracing::warn!(error = %e, "applying an effect failed");
                    }
                }
                me.spawn_pending();
                me.notify.notify_waiters();
            });
        }
    }
}

/// The service over shared coordinator state.
#[derive(Debug, Clone)]
pub struct Service {
    core: Arc<Mutex<Coordinator>>,
    /// Woken whenever a task may have become leasable.
    notify: Arc<Notify>,
    metrics: Arc<Metrics>,
    executor: Executor,
}

impl Service {
    /// Wraps shared state.
    pub fn new(core: Arc<Mutex<Coordinator>>, notify: Arc<Notify>, metrics: Arc<Metrics>) -> Self {
        let executor = Executor::new(core.clone(), notify.clone());
        Service {
            core,
            notify,
            metrics,
            executor,
        }
    }

    fn core(&self) -> Result<MutexGuard<'_, Coordinator>, Status> {
        self.core
            .lock()
            .map_err(|_| Status::internal("coordinator state poisoned by an earlier panic"))
    }

    /// Refuses a caller without `want`'s token (counted as `wrong_role`).
    fn require<T>(&self, req: &Request<T>, want: Role, rpc: &str) -> Result<(), Status> {
        match req.extensions().get::<Role>() {
            Some(Role::Any) => Ok(()),
            Some(r) if *r == want => Ok(()),
            _ => {
                self.metrics.refuse(rpc, "wrong_role");
                Err(Status::permission_denied(format!(
                    "{rpc} needs the {} token",
                    match want {
                        Role::Operator => "operator",
                        _ => "worker",
                    }
                )))
            }
        }
    }
}

/// Maps an error to the gRPC status a client can act on.
pub fn status_of(e: CoordError) -> Status {
    match &e {
        CoordError::Spec { .. } | CoordError::Request { .. } => {
            Status::invalid_argument(e.to_string())
        }
        CoordError::Plan(_) => Status::invalid_argument(e.to_string()),
        CoordError::Busy(_) => Status::resource_exhausted(e.to_string()),
        _ => Status::internal(e.to_string()),
    }
}

fn fail_kind(r: &rpc::FailRequest) -> FailKind {
    if r.handed_back {
        FailKind::HandedBack
    } else if r.environmental {
        FailKind::Environment
    } else {
        FailKind::Task
    }
}

#[tonic::async_trait]
impl coordinator_server::Coordinator for Service {
    async fn register(
        &self,
        req: Request<rpc::RegisterRequest>,
    ) -> Result<Response<rpc::RegisterResponse>, Status> {
        self.require(&req, Role::Worker, "register")?;
        let r = req.into_inner();
        let mut core = self.core()?;
        let id = core
            .register(r.protocol_version, &r.name, r.threads)
            .map_err(|e| match e {
                CoordError::Request { ref field, .. } if field == "protocol_version" => {
                    Status::failed_precondition(e.to_string())
                }
                e => status_of(e),
            })?;
        Ok(Response::new(rpc::RegisterResponse {
            worker_id: id.0,
            heartbeat_ms: core.heartbeat_ms,
        }))
    }

    async fn lease(
        &self,
        req: Request<rpc::LeaseRequest>,
    ) -> Result<Response<rpc::LeaseResponse>, Status> {
        self.require(&req, Role::Worker, "lease")?;
        let r = req.into_inner();
        let wait = Duration::from_millis(r.wait_ms.min(MAX_WAIT_MS));
        let until = tokio::time::Instant::now() + wait;
        loop {
            let notified = self.notify.notified();
            let t0 = std::time::Instant::now();
            let got = self
                .core()?
                .lease(WorkerId(r.worker_id))
                .map_err(status_of)?;
            self.metrics.time("lease", t0);
            if let Some(l) = got {
                let kind = if l.is_label {
                    rpc::TaskKind::Label
                } else {
                    rpc::TaskKind::Shard
                };
                return Ok(Response::new(rpc::LeaseResponse {
                    lease: Some(rpc::Lease {
                        job_id: l.job.0,
                        task_id: l.grant.task.0,
                        lease_id: l.grant.lease.0,
                        deadline_ms: l.grant.deadline_ms,
                        kind: kind as i32,
                        task: Some(farm_rpc::wire::task_to_pb(&l.doc)),
                    }),
                }));
            }
            let now = tokio::time::Instant::now();
            if now >= until {
                return Ok(Response::new(rpc::LeaseResponse { lease: None }));
            }
            // Wake on a state change, or poll for expiries every 200 ms.
            let step = (until - now).min(Duration::from_millis(200));
            let _ = tokio::time::timeout(step, notified).await;
        }
    }

    async fn heartbeat(
        &self,
        req: Request<rpc::HeartbeatRequest>,
    ) -> Result<Response<rpc::HeartbeatResponse>, Status> {
        self.require(&req, Role::Worker, "heartbeat")?;
        let t0 = std::time::Instant::now();
        let r = req.into_inner();
        let d = self
            .core()?
            .heartbeat(
                WorkerId(r.worker_id),
                JobId(r.job_id),
                TaskId(r.task_id),
                LeaseId(r.lease_id),
            )
            .map_err(status_of)?;
        self.metrics.time("heartbeat", t0);
        Ok(Response::new(rpc::HeartbeatResponse {
            keep_going: d.is_some(),
            deadline_ms: d.unwrap_or(0),
        }))
    }

    async fn complete(
        &self,
        req: Request<rpc::CompleteRequest>,
    ) -> Result<Response<rpc::CompleteResponse>, Status> {
        self.require(&req, Role::Worker, "complete")?;
        let t0 = std::time::Instant::now();
        let r = req.into_inner();
        let (completion, effects) = {
            let mut core = self.core()?;
            let c = core
                .complete(
                    WorkerId(r.worker_id),
                    JobId(r.job_id),
                    TaskId(r.task_id),
                    LeaseId(r.lease_id),
                    farm_rpc::wire::result_from_pb(r.result.as_ref())
                        .map_err(|e| CoordError::request("result", e.to_string())),
                )
                .map_err(status_of)?;
            (c, core.take_effects())
        };
        self.executor.spawn(effects);
        let refused = match completion {
            Completion::Committed => None,
            Completion::Refused(reason) => Some(reason),
            // Hashing and moving a shard (on object storage: a GET, a copy and a delete) takes
            // long: the lock is released meanwhile, the task runs on the publication deadline,
            // and the publication is its own task — dropping this handler (the worker gave up
            // or died) does not drop it.
            Completion::Publish(p) => self
                .executor
                .publish(*p)
                .await
                .map_err(|e| Status::internal(format!("publishing: {e}")))?
                .map_err(status_of)?,
        };
        self.notify.notify_waiters();
        self.metrics.time("complete", t0);
        Ok(Response::new(match refused {
            None => rpc::CompleteResponse {
                accepted: true,
                reason: String::new(),
            },
            Some(reason) => rpc::CompleteResponse {
                accepted: false,
                reason,
            },
        }))
    }

    async fn fail(
        &self,
        req: Request<rpc::FailRequest>,
    ) -> Result<Response<rpc::FailResponse>, Status> {
        self.require(&req, Role::Worker, "fail")?;
        let r = req.into_inner();
        if r.error.len() > MAX_ERROR_BYTES {
            self.metrics.refuse("fail", "bad_request");
            return Err(Status::invalid_argument("error: longer than 64 KiB"));
        }
        let t0 = std::time::Instant::now();
        let effects = {
            let mut core = self.core()?;
            core.fail(
                WorkerId(r.worker_id),
                JobId(r.job_id),
                TaskId(r.task_id),
                LeaseId(r.lease_id),
                &r.error,
                fail_kind(&r),
            )
            .map_err(status_of)?;
            core.take_effects()
        };
        self.executor.spawn(effects);
        self.metrics.time("fail", t0);
        self.notify.notify_waiters();
        Ok(Response::new(rpc::FailResponse {}))
    }

    async fn submit(
        &self,
        req: Request<rpc::SubmitRequest>,
    ) -> Result<Response<rpc::SubmitResponse>, Status> {
        self.require(&req, Role::Operator, "submit")?;
        let r = req.into_inner();
        let refuse = |e: CoordError| {
            self.metrics.refuse("submit", "bad_spec");
            status_of(e)
        };
        if r.priority > 100 {
            return Err(refuse(CoordError::request(
                "priority",
                format!("expected 1..=100 (0 means 1), got {}", r.priority),
            )));
        }
        let priority = r.priority.max(1);
        let mut spec = JobSpec::parse_resolved("<request>", &r.spec_toml)
            .map_err(|e| refuse(CoordError::from(e)))?;
        // Normalising `out` reads the file system: without the lock.
        let roots = self.core()?.roots().clone();
        spec.out = roots.admit(&spec.out).map_err(refuse)?;
        let admission = self
            .core()?
            .prepare_submit(spec, r.resume)
            .map_err(refuse)?;
        let spec = match admission {
            Admission::Resume(id) => {
                return Ok(Response::new(rpc::SubmitResponse {
                    job_id: id.0,
                    resumed: true,
                }))
            }
            Admission::New(spec) => spec,
        };
        // The output probe (a write and a delete, on object storage two round trips) and the
        // job's build (every task of a large job) run with the lock released.
        let now = self.core()?.now_ms();
        let job = tokio::task::spawn_blocking(move || {
            check_output(&spec)?;
            Job::new(*spec, priority, now)
        })
        .await
        .map_err(|e| Status::internal(format!("building the job: {e}")))?
        .map_err(refuse)?;
        let (id, resumed) = self.core()?.commit_submit(job, r.resume).map_err(refuse)?;
        self.executor.spawn_pending();
        self.notify.notify_waiters();
        Ok(Response::new(rpc::SubmitResponse {
            job_id: id.0,
            resumed,
        }))
    }

    async fn status(
        &self,
        req: Request<rpc::StatusRequest>,
    ) -> Result<Response<rpc::JobStatus>, Status> {
        self.require(&req, Role::Operator, "status")?;
        let t0 = std::time::Instant::now();
        let r = req.into_inner();
        let v = self.core()?.status(JobId(r.job_id)).map_err(status_of)?;
        self.metrics.time("status", t0);
        Ok(Response::new(rpc::JobStatus::from(v)))
    }

    async fn list_jobs(
        &self,
        req: Request<rpc::ListJobsRequest>,
    ) -> Result<Response<rpc::ListJobsResponse>, Status> {
        self.require(&req, Role::Operator, "list_jobs")?;
        let jobs = self
            .core()?
            .list()
            .into_iter()
            .map(rpc::JobStatus::from)
            .collect();
        Ok(Response::new(rpc::ListJobsResponse { jobs }))
    }

    type WatchStream = Pin<Box<dyn Stream<Item = Result<rpc::JobStatus, Status>> + Send + 'static>>;

    async fn watch(
        &self,
        req: Request<rpc::WatchRequest>,
    ) -> Result<Response<Self::WatchStream>, Status> {
        self.require(&req, Role::Operator, "watch")?;
        let r = req.into_inner();
        let job = JobId(r.job_id);
        let first = self.core()?.status(job).map_err(status_of)?;
        let interval = Duration::from_millis(r.interval_ms.clamp(50, 60_000));
        let core = self.core.clone();
        let (tx, rx) = tokio::sync::mpsc::channel(4);
        tokio::spawn(async move {
            let mut last = None;
            let mut next = Some(first);
            loop {
                if let Some(v) = next.take() {
                    let over = v.is_over();
                    let pb = rpc::JobStatus::from(v);
                    if last.as_ref() != Some(&pb) {
                        last = Some(pb.clone());
                        if tx.send(Ok(pb)).await.is_err() {
                            return;
                        }
                    }
                    if over {
                        return;
                    }
                }
                tokio::time::sleep(interval).await;
                let v = match core.lock() {
                    Ok(c) => c.status(job),
                    Err(_) => return,
                };
                match v {
                    Ok(v) => next = Some(v),
                    Err(e) => {
                        let _ = tx.send(Err(status_of(e))).await;
                        return;
                    }
                }
            }
        });
        Ok(Response::new(Box::pin(
            tokio_stream::wrappers::ReceiverStream::new(rx),
        )))
    }

    async fn cancel(
        &self,
        req: Request<rpc::CancelRequest>,
    ) -> Result<Response<rpc::CancelResponse>, Status> {
        self.require(&req, Role::Operator, "cancel")?;
        let r = req.into_inner();
        let cancelled = self.core()?.cancel(JobId(r.job_id)).map_err(status_of)?;
        self.notify.notify_waiters();
        Ok(Response::new(rpc::CancelResponse { cancelled }))
    }
}
