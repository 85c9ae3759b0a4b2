//! The worker's pull loop (design §8): register, lease (long-poll), run the task while
//! heartbeating, complete or fail — every call naming (job, task, lease); on a stop request
//! hand the lease back. Tasks run on one
//! executor thread that owns the renderer (a GL context is bound to its thread); label tasks
//! fan out over `threads`. A shard is written under the lease's temporary name; the coordinator
//! publishes it only if it accepts the completion.

use std::sync::mpsc as std_mpsc;
use std::time::Duration;

use tokio::sync::{oneshot, watch};
use tracing::{info, warn};

use farm_dataset::Location;
use farm_plan::render_config::RenderConfig;
use farm_plan::task_doc::{TaskDoc, TaskResult};
use farm_schemas::pb::{rpc, PROTOCOL_VERSION};
use farm_worker::render::Renderer;
use farm_worker::task_run::{discard, run_label, run_shard};
use farm_worker::WorkerError;

use farm_rpc::client::{connect, Client, ClientConfig};

/// Why a worker stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    /// The coordinator could not be reached, or refused the worker.
    #[error("{0}")]
    Coordinator(String),
}

impl From<farm_rpc::RpcError> for AgentError {
    fn from(e: farm_rpc::RpcError) -> Self {
        AgentError::Coordinator(e.to_string())
    }
}

/// Result alias for the agent.
pub type Result<T> = std::result::Result<T, AgentError>;

/// How a worker runs.
#[derive(Debug, Clone)]
pub struct AgentConfig {
    /// The coordinator.
    pub client: ClientConfig,
    /// Name in logs and status.
    pub name: String,
    /// Threads for label tasks.
    pub threads: usize,
    /// Give up after the coordinator has been unreachable this long.
    pub give_up_after: Duration,
}

/// What a worker did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct AgentStats {
    /// Tasks completed and accepted.
    pub completed: u64,
    /// Completions refused (stale lease).
    pub refused: u64,
    /// Tasks failed.
    pub failed: u64,
    /// Leases handed back on stop.
    pub handed_back: u64,
}

/// Pause after a failure of this machine before asking for more work.
const ENVIRONMENT_BACKOFF: Duration = Duration::from_secs(2);

/// Why a task did not produce a result.
struct Failure {
    message: String,
    /// The machine, not the task, failed (see [`WorkerError::is_environmental`]).
    environmental: bool,
}

impl Failure {
    fn of(e: &WorkerError) -> Self {
        Failure {
            message: e.to_string(),
            environmental: e.is_environmental(),
        }
    }
}

impl From<String> for Failure {
    fn from(message: String) -> Self {
        Failure {
            message,
            environmental: false,
        }
    }
}

type Job = (
    TaskDoc,
    oneshot::Sender<std::result::Result<TaskResult, Failure>>,
);

/// The executor thread: owns the renderer, runs one task at a time.
fn executor(threads: usize) -> std_mpsc::Sender<Job> {
    let (tx, rx) = std_mpsc::channel::<Job>();
    std::thread::Builder::new()
        .name("farm-executor".into())
        .spawn(move || {
            let mut renderer: Option<(RenderConfig, Renderer)> = None;
            for (doc, reply) in rx {
                let out = run_doc(&doc, threads, &mut renderer);
                let _ = reply.send(out);
            }
        })
        .ok();
    tx
}

fn run_doc(
    doc: &TaskDoc,
    threads: usize,
    renderer: &mut Option<(RenderConfig, Renderer)>,
) -> std::result::Result<TaskResult, Failure> {
    match doc {
        TaskDoc::Label {
            generation,
            first,
            count,
        } => {
            let r = run_label(generation, *first, *count, threads).map_err(|e| Failure::of(&e))?;
            Ok(TaskResult::Label(r))
        }
        TaskDoc::Shard {
            generation,
            render,
            tmp,
            task,
        } => {
            if renderer.as_ref().is_none_or(|(c, _)| c != render) {
                *renderer = None;
                let r = Renderer::new(render.clone()).map_err(|e| Failure::of(&e))?;
                *renderer = Some((render.clone(), r));
            }
            let Some((_, r)) = renderer.as_ref() else {
                return Err(Failure::from("no renderer".to_string()));
            };
            let res = run_shard(generation, r, tmp, task).map_err(|e| {
                discard(tmp);
                Failure::of(&e)
            })?;
            Ok(TaskResult::Shard(res))
        }
    }
}

async fn connect_retrying(cfg: &AgentConfig, stop: &mut watch::Receiver<bool>) -> Result<Client> {
    let started = tokio::time::Instant::now();
    loop {
        match connect(&cfg.client).await {
            Ok(c) => return Ok(c),
            Err(e) if started.elapsed() < cfg.give_up_after => {
                warn!(error = %e, "coordinator unreachable, retrying");
                tokio::select! {
                    _ = tokio::time::sleep(Duration::from_millis(500)) => {}
                    _ = stop.changed() => return Err(AgentError::Coordinator("stopped".into())),
                }
            }
            Err(e) => return Err(e.into()),
        }
    }
}

async fn register(client: &mut Client, cfg: &AgentConfig) -> Result<(u64, Duration)> {
    let started = tokio::time::Instant::now();
    let mut pause = Duration::from_millis(200);
    let reg = loop {
        let r = client
            .register(rpc::RegisterRequest {
                protocol_version: PROTOCOL_VERSION,
                name: cfg.name.clone(),
                threads: cfg.threads as u32,
            })
            .await;
        match r {
            Ok(r) => break r.into_inner(),
            // A coordinator at its worker limit or registration rate: the slot frees up when
            // idle registrations expire, so wait (with back-off) rather than exit.
            Err(s)
                if s.code() == tonic::Code::ResourceExhausted
                    && started.elapsed() < cfg.give_up_after =>
            {
                warn!(error = %s.message(), "coordinator busy; registering again shortly");
                tokio::time::sleep(pause).await;
                pause = (pause * 2).min(Duration::from_secs(5));
            }
            Err(s) => {
                return Err(AgentError::Coordinator(format!(
                    "register: {}",
                    s.message()
                )))
            }
        }
    };
    info!(worker = reg.worker_id, name = %cfg.name, "registered");
    Ok((
        reg.worker_id,
        Duration::from_millis(reg.heartbeat_ms.clamp(100, 60_000)),
    ))
}

/// Runs until `stop` turns true or the coordinator stays unreachable for `give_up_after`.
pub async fn run(cfg: AgentConfig, mut stop: watch::Receiver<bool>) -> Result<AgentStats> {
    let mut stats = AgentStats::default();
    let exec = executor(cfg.threads.max(1));
    let mut client = connect_retrying(&cfg, &mut stop).await?;
    let (mut worker_id, mut beat) = register(&mut client, &cfg).await?;
    let mut unreachable_since: Option<tokio::time::Instant> = None;
    loop {
        if *stop.borrow() {
            return Ok(stats);
        }
        let lease = tokio::select! {
            r = client.lease(rpc::LeaseRequest { worker_id, wait_ms: 2000 }) => r,
            _ = stop.changed() => return Ok(stats),
        };
        match lease {
            Ok(r) => {
                unreachable_since = None;
                if let Some(l) = r.into_inner().lease {
                    if !one_task(
                        &mut client,
                        worker_id,
                        beat,
                        &exec,
                        &mut stop,
                        l,
                        &mut stats,
                    )
                    .await
                    {
                        return Ok(stats);
                    }
                }
            }
            // Most likely a restarted coordinator that no longer knows this worker.
            Err(s) if s.code() == tonic::Code::InvalidArgument => {
                warn!(error = %s.message(), "lease refused; registering again");
                (worker_id, beat) = register(&mut client, &cfg).await?;
            }
            // At the coordinator's lease cap for this worker: not an outage.
            Err(s) if s.code() == tonic::Code::ResourceExhausted => {
                warn!(error = %s.message(), "lease refused for now");
                tokio::time::sleep(Duration::from_secs(1)).await;
            }
            Err(s) => {
                let since = *unreachable_since.get_or_insert_with(tokio::time::Instant::now);
                if since.elapsed() > cfg.give_up_after {
                    return Err(AgentError::Coordinator(format!(
                        "coordinator unreachable for {:?}: {}",
                        cfg.give_up_after,
                        s.message()
                    )));
                }
                tokio::time::sleep(Duration::from_millis(300)).await;
            }
        }
    }
}

/// Runs one leased task; false when the worker should stop.
async fn one_task(
    client: &mut Client,
    worker_id: u64,
    beat: Duration,
    exec: &std_mpsc::Sender<Job>,
    stop: &mut watch::Receiver<bool>,
    lease: rpc::Lease,
    stats: &mut AgentStats,
) -> bool {
    let (job_id, task_id, lease_id) = (lease.job_id, lease.task_id, lease.lease_id);
    let fail = |error: String, handed_back: bool| rpc::FailRequest {
        worker_id,
        job_id,
        task_id,
        lease_id,
        error,
        handed_back,
        environmental: false,
    };
    let doc: TaskDoc = match farm_rpc::wire::task_from_pb(lease.task.as_ref()) {
        Ok(d) => d,
        Err(e) => {
            stats.failed += 1;
            let _ = client
                .fail(fail(format!("task document: {e}"), false))
                .await;
            return true;
        }
    };
    let tmp: Option<Location> = match &doc {
        TaskDoc::Shard { tmp, .. } => Some(tmp.clone()),
        TaskDoc::Label { .. } => None,
    };
    let (tx, mut rx) = oneshot::channel();
    if exec.send((doc, tx)).is_err() {
        let _ = client.fail(fail("executor thread gone".into(), true)).await;
        return false;
    }
    info!(job = job_id, task = task_id, "task started");
    let mut ticker = tokio::time::interval(beat);
    ticker.tick().await;
    let outcome = loop {
        tokio::select! {
            r = &mut rx => break Some(r.unwrap_or_else(|_| Err(Failure::from("executor thread stopped".to_string())))),
            _ = ticker.tick() => {
                let hb = client.heartbeat(rpc::HeartbeatRequest { worker_id, job_id, task_id, lease_id }).await;
                if let Ok(h) = hb {
                    if !h.into_inner().keep_going {
                        warn!(task = task_id, "lease lost; abandoning the task");
                        break None;
                    }
                }
            }
            _ = stop.changed() => {
                info!(task = task_id, "stopping: handing the lease back");
                let _ = client.fail(fail("worker stopping".into(), true)).await;
                stats.handed_back += 1;
                if let Some(t) = &tmp { discard(t); }
                return false;
            }
        }
    };
    match outcome {
        None => {
            // The executor finishes the task in the background; its output is never published.
            if let Some(t) = &tmp {
                discard(t);
            }
            true
        }
        Some(Ok(result)) => {
            match client
                .complete(rpc::CompleteRequest {
                    worker_id,
                    job_id,
                    task_id,
                    lease_id,
                    result: Some(farm_rpc::wire::result_to_pb(&result)),
                })
                .await
            {
                Ok(r) if r.get_ref().accepted => {
                    stats.completed += 1;
                    info!(task = task_id, "task completed");
                }
                Ok(r) => {
                    stats.refused += 1;
                    warn!(task = task_id, reason = %r.get_ref().reason, "completion refused");
                    if let Some(t) = &tmp {
                        discard(t);
                    }
                }
                Err(s) => {
                    stats.refused += 1;
                    warn!(task = task_id, error = %s.message(), "completion failed");
                }
            }
            true
        }
        Some(Err(e)) => {
            stats.failed += 1;
            warn!(task = task_id, error = %e.message, environmental = e.environmental, "task failed");
            let environmental = e.environmental;
            let _ = client
                .fail(rpc::FailRequest {
                    environmental,
                    ..fail(e.message, false)
                })
                .await;
            if environmental {
                // The machine is at fault (disk full): give it time before leasing again, so
                // an outage does not spin through the job's tasks.
                tokio::select! {
                    _ = tokio::time::sleep(ENVIRONMENT_BACKOFF) => {}
                    _ = stop.changed() => return false,
                }
            }
            true
        }
    }
}
