//! The gRPC handlers: decode, validate, delegate to [`Coordinator`], map errors to `Status`.

use std::pin::Pin;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use tokio::sync::Notify;
use tokio_stream::Stream;
use tonic::{Request, Response, Status};

use farm_schemas::pb::rpc::{self, coordinator_server};

use crate::core::{Coordinator, StatusView};
use crate::error::CoordError;
use crate::job::ShardDigest;
use crate::spec::JobSpec;
use crate::tasks::{FailKind, LeaseId, TaskId, WorkerId};

/// Longest long-poll a worker may ask for.
pub const MAX_WAIT_MS: u64 = 30_000;

/// The service over shared coordinator state.
#[derive(Debug, Clone)]
pub struct Service {
    core: Arc<Mutex<Coordinator>>,
    /// Woken whenever a task may have become leasable.
    notify: Arc<Notify>,
}

impl Service {
    /// Wraps shared state.
    pub fn new(core: Arc<Mutex<Coordinator>>, notify: Arc<Notify>) -> Self {
        Service { core, notify }
    }

    fn core(&self) -> Result<MutexGuard<'_, Coordinator>, Status> {
        self.core
            .lock()
            .map_err(|_| Status::internal("coordinator state poisoned by an earlier panic"))
    }
}

/// Maps an error to the gRPC status a client can act on.
pub fn status_of(e: CoordError) -> Status {
    match &e {
        CoordError::Spec { .. } | CoordError::Request { .. } => {
            Status::invalid_argument(e.to_string())
        }
        CoordError::Worker(w) if w.is_input_error() => Status::invalid_argument(e.to_string()),
        _ => Status::internal(e.to_string()),
    }
}

fn view_to_pb(v: StatusView) -> rpc::JobStatus {
    rpc::JobStatus {
        job_id: v.job,
        state: v.state,
        phases: v
            .phases
            .into_iter()
            .map(|p| rpc::PhaseProgress {
                name: p.name,
                total: p.total,
                done: p.done,
                running: p.running,
                quarantined: p.quarantined,
                elapsed_s: p.elapsed_s,
            })
            .collect(),
        workers: v.workers,
        out: v.out,
        error: v.error,
        summary_json: v.summary_json,
    }
}

#[tonic::async_trait]
impl coordinator_server::Coordinator for Service {
    async fn register(
        &self,
        req: Request<rpc::RegisterRequest>,
    ) -> Result<Response<rpc::RegisterResponse>, Status> {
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
        let r = req.into_inner();
        let wait = Duration::from_millis(r.wait_ms.min(MAX_WAIT_MS));
        let until = tokio::time::Instant::now() + wait;
        loop {
            let notified = self.notify.notified();
            let got = self
                .core()?
                .lease(WorkerId(r.worker_id))
                .map_err(status_of)?;
            if let Some(l) = got {
                let kind = if l.is_label {
                    rpc::TaskKind::Label
                } else {
                    rpc::TaskKind::Shard
                };
                return Ok(Response::new(rpc::LeaseResponse {
                    lease: Some(rpc::Lease {
                        job_id: l.job,
                        task_id: l.grant.task.0,
                        attempt: l.grant.lease.0,
                        deadline_ms: l.grant.deadline_ms,
                        kind: kind as i32,
                        payload: l.payload,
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
        let r = req.into_inner();
        let d = self
            .core()?
            .heartbeat(WorkerId(r.worker_id), TaskId(r.task_id), LeaseId(r.attempt))
            .map_err(status_of)?;
        Ok(Response::new(rpc::HeartbeatResponse {
            keep_going: d.is_some(),
            deadline_ms: d.unwrap_or(0),
        }))
    }

    async fn complete(
        &self,
        req: Request<rpc::CompleteRequest>,
    ) -> Result<Response<rpc::CompleteResponse>, Status> {
        let r = req.into_inner();
        let (task, lease) = (TaskId(r.task_id), LeaseId(r.attempt));
        // Hashing a shard (on object storage: downloading it) takes long; do it without
        // holding the coordinator, so heartbeats and leases of other workers go on meanwhile.
        let target = self.core()?.shard_temp(task, lease);
        let digest = match target {
            Some((store, rel)) => {
                tokio::task::spawn_blocking(move || ShardDigest::of(&store, &rel))
                    .await
                    .ok()
                    .and_then(|d| d.ok().flatten())
            }
            None => None,
        };
        let out = self
            .core()?
            .complete_with(WorkerId(r.worker_id), task, lease, &r.result, digest)
            .map_err(status_of)?;
        self.notify.notify_waiters();
        Ok(Response::new(match out {
            Ok(()) => rpc::CompleteResponse {
                accepted: true,
                reason: String::new(),
            },
            Err(reason) => rpc::CompleteResponse {
                accepted: false,
                reason,
            },
        }))
    }

    async fn fail(
        &self,
        req: Request<rpc::FailRequest>,
    ) -> Result<Response<rpc::FailResponse>, Status> {
        let r = req.into_inner();
        if r.error.len() > 64 * 1024 {
            return Err(Status::invalid_argument("error: longer than 64 KiB"));
        }
        self.core()?
            .fail(
                WorkerId(r.worker_id),
                TaskId(r.task_id),
                LeaseId(r.attempt),
                &r.error,
                if r.handed_back {
                    FailKind::HandedBack
                } else if r.environmental {
                    FailKind::Environment
                } else {
                    FailKind::Task
                },
            )
            .map_err(status_of)?;
        self.notify.notify_waiters();
        Ok(Response::new(rpc::FailResponse {}))
    }

    async fn submit(
        &self,
        req: Request<rpc::SubmitRequest>,
    ) -> Result<Response<rpc::SubmitResponse>, Status> {
        let r = req.into_inner();
        let spec = JobSpec::parse("<request>", &r.spec_toml).map_err(status_of)?;
        let (job_id, resumed) = self.core()?.submit(spec, r.resume).map_err(status_of)?;
        self.notify.notify_waiters();
        Ok(Response::new(rpc::SubmitResponse { job_id, resumed }))
    }

    async fn status(
        &self,
        req: Request<rpc::StatusRequest>,
    ) -> Result<Response<rpc::JobStatus>, Status> {
        let r = req.into_inner();
        let v = self.core()?.status(r.job_id).map_err(status_of)?;
        Ok(Response::new(view_to_pb(v)))
    }

    type WatchStream = Pin<Box<dyn Stream<Item = Result<rpc::JobStatus, Status>> + Send + 'static>>;

    async fn watch(
        &self,
        req: Request<rpc::WatchRequest>,
    ) -> Result<Response<Self::WatchStream>, Status> {
        let r = req.into_inner();
        let first = self.core()?.status(r.job_id).map_err(status_of)?;
        let interval = Duration::from_millis(r.interval_ms.clamp(50, 60_000));
        let core = self.core.clone();
        let (tx, rx) = tokio::sync::mpsc::channel(4);
        tokio::spawn(async move {
            let mut last = None;
            let mut next = Some(first);
            loop {
                if let Some(v) = next.take() {
                    let pb = view_to_pb(v);
                    let terminal = matches!(pb.state.as_str(), "finished" | "failed" | "cancelled");
                    if last.as_ref() != Some(&pb) {
                        last = Some(pb.clone());
                        if tx.send(Ok(pb)).await.is_err() {
                            return;
                        }
                    }
                    if terminal {
                        return;
                    }
                }
                tokio::time::sleep(interval).await;
                let v = match core.lock() {
                    Ok(c) => c.status(r.job_id),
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
        let r = req.into_inner();
        let cancelled = self.core()?.cancel(r.job_id).map_err(status_of)?;
        self.notify.notify_waiters();
        Ok(Response::new(rpc::CancelResponse { cancelled }))
    }
}
