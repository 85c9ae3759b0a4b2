//! `farm bench coordinator`: the coordinator alone, over real gRPC on loopback, with durable
//! commits — `jobs` jobs submitted together, simulated workers lease a task (of whichever job
//! the fair-share scheduler picks), complete it with a minimal valid label record and lease
//! again. Reports lease round trips per second and the lease latency distribution. With
//! `status_pollers`, that many operators poll ListJobs and Status in a loop meanwhile (a lease
//! must not wait on them); with `seconds`, the workers stop after that long instead of at the
//! last task (for jobs of a million tasks).

use std::time::{Duration, Instant};

use serde::Serialize;

use farm_plan::task_doc::{LabelResult, TaskDoc, TaskResult};
use farm_plan::SceneOutcome;
use farm_schemas::pb::{rpc, PROTOCOL_VERSION};
use farm_schemas::RejectReason;

use crate::error::{LabError, Result};
use farm_coordinator::server::{start, ServerConfig, Tokens};
use farm_rpc::client::{connect, ClientConfig};

/// What the benchmark runs.
#[derive(Debug, Clone, Serialize)]
pub struct CoordLoad {
    /// Simulated workers running concurrently.
    pub workers: usize,
    /// gRPC connections they share.
    pub connections: usize,
    /// Jobs submitted together.
    pub jobs: usize,
    /// One-scene label tasks per job.
    pub tasks: u32,
    /// Simulated task run time between lease and completion (ms).
    pub think_ms: u64,
    /// Operators polling ListJobs and Status in a loop.
    pub status_pollers: usize,
    /// Stop after this long (s); 0: at the last task.
    pub seconds: f64,
}

/// What the benchmark measured.
#[derive(Debug, Clone, Serialize)]
pub struct CoordBench {
    /// Simulated workers running concurrently.
    pub workers: usize,
    /// Jobs running at once.
    pub jobs: usize,
    /// Simulated task run time between lease and completion (ms).
    pub think_ms: u64,
    /// gRPC connections they share.
    pub connections: usize,
    /// Tasks leased and completed.
    pub round_trips: u64,
    /// Wall time (s).
    pub elapsed_s: f64,
    /// Lease + complete round trips per second.
    pub round_trips_per_s: f64,
    /// Lease RPC latency percentiles (ms).
    pub lease_p50_ms: f64,
    /// 99th percentile.
    pub lease_p99_ms: f64,
    /// Largest.
    pub lease_max_ms: f64,
    /// Operators polling status meanwhile.
    pub status_pollers: usize,
    /// ListJobs + Status calls they completed per second.
    pub status_calls_per_s: f64,
    /// Status call latency, 99th percentile (ms).
    pub status_p99_ms: f64,
}

/// A minimal valid label record for a leased task: every scene of its range, rejected.
fn result_for(
    doc: &TaskDoc,
    keys: &[(farm_schemas::SceneId, farm_schemas::SceneKey)],
) -> std::result::Result<rpc::complete_request::Result, String> {
    let TaskDoc::Label { first, count, .. } = doc else {
        return Err("the bench leased a task that is not a label task".into());
    };
    let outcomes = (*first..first + count)
        .filter_map(|i| keys.get(i as usize))
        .map(|&(id, key)| SceneOutcome::Rejected {
            id,
            key,
            reason: RejectReason::Drifted { max_drift_m: 1.0 },
        })
        .collect();
    Ok(farm_rpc::wire::result_to_pb(&TaskResult::Label(
        LabelResult { outcomes },
    )))
}

fn percentile(sorted: &[Duration], p: f64) -> f64 {
    sorted
        .get(((sorted.len() as f64 * p) as usize).min(sorted.len().saturating_sub(1)))
        .map_or(0.0, |d| d.as_secs_f64() * 1000.0)
}

/// Runs `jobs` jobs of `tasks` one-scene label tasks each through `workers` simulated workers.
pub async fn run(load: &CoordLoad) -> Result<CoordBench> {
    let CoordLoad {
        workers,
        connections,
        jobs,
        tasks,
        think_ms,
        status_pollers,
        seconds,
    } = load.clone();
    let dir = std::env::temp_dir().join(format!(
        "farm-bench-coord-{}-{jobs}-{workers}-{think_ms}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    let mut cfg = ServerConfig::local(
        dir.join("state"),
        vec![farm_dataset::Location::Local(dir.clone())],
    );
    cfg.tokens = Tokens::new("bench-operator".into(), "bench-worker".into())?;
    // The bench measures the lease path, not admission: jobs of a million tasks are admitted
    // (their label results, the bulk of the admission estimate, are never kept here).
    cfg.limits.memory_budget = u64::MAX;
    cfg.limits.max_scenes_per_job = u64::MAX;
    let server = start(cfg).await?;
    let client = |token: &str| ClientConfig {
        endpoint: format!("http://{}", server.addr),
        token: Some(token.into()),
        ca: None,
    };
    let mut operator = connect(&client("bench-operator")).await?;
    let mut clients = Vec::new();
    for _ in 0..connections.max(1) {
        clients.push(connect(&client("bench-worker")).await?);
    }
    let mut job_ids = Vec::new();
    for j in 0..jobs.max(1) {
        let spec = format!(
            "out = {:?}\npreset = \"smoke\"\n[generation]\ntower = {{ params = [1], scenes_per_param = {tasks} }}\nclutter = {{ params = [2], scenes_per_param = 0 }}\njenga = {{ params = [5], scenes_per_param = 0 }}\n[tasks]\nscenes_per_task = 1\nlease_s = 600\n",
            dir.join(format!("out-{j}")).display().to_string()
        );
        let job = operator
            .submit(rpc::SubmitRequest {
                spec_toml: spec,
                resume: false,
                priority: 1,
            })
            .await
            .map_err(|s| LabError::Other(s.message().to_string()))?
            .into_inner()
            .job_id;
        job_ids.push(job);
    }
    // The job's scene keys, as the spec above enumerates them.
    let mut generation = farm_plan::Preset::Smoke.spec();
    generation.tower = farm_plan::spec::KindSpec {
        params: vec![1],
        scenes_per_param: tasks,
    };
    generation.clutter.scenes_per_param = 0;
    generation.jenga.scenes_per_param = 0;
    let keys: Vec<_> = generation
        .scenes()
        .iter()
        .filter_map(|s| match s {
            farm_plan::SceneSource::Generated(id, k) => Some((*id, *k)),
            farm_plan::SceneSource::Explicit(_) => None,
        })
        .collect();
    let keys = std::sync::Arc::new(keys);
    let started = Instant::now();
    let deadline = (seconds > 0.0).then(|| started + Duration::from_secs_f64(seconds));
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let mut pollers = Vec::new();
    for _ in 0..status_pollers {
        let mut op = operator.clone();
        let stop = stop.clone();
        let first = job_ids.first().copied().unwrap_or(1);
        pollers.push(tokio::spawn(async move {
            let mut lat = Vec::new();
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                let t = Instant::now();
                op.list_jobs(rpc::ListJobsRequest {})
                    .await
                    .map_err(|e| format!("list_jobs: {}", e.message()))?;
                op.status(rpc::StatusRequest { job_id: first })
                    .await
                    .map_err(|e| format!("status: {}", e.message()))?;
                lat.push(t.elapsed());
            }
            Ok::<_, String>(lat)
        }));
    }
    let mut handles = Vec::new();
    for k in 0..workers.max(1) {
        let mut c = clients[k % clients.len()].clone();
        let keys = keys.clone();
        // A simulated worker's failure fails the bench: figures from workers that quietly
        // stopped would be wrong, not slow.
        handles.push(tokio::spawn(async move {
            let mut lat = Vec::new();
            // Past the coordinator's registration burst, a fleet registers at its rate: wait.
            let r = loop {
                match c
                    .register(rpc::RegisterRequest {
                        protocol_version: PROTOCOL_VERSION,
                        name: format!("sim-{k}"),
                        threads: 1,
                    })
                    .await
                {
                    Ok(r) => break r,
                    Err(e) if e.code() == tonic::Code::ResourceExhausted => {
                        tokio::time::sleep(Duration::from_millis(100)).await;
                    }
                    Err(e) => return Err(format!("register: {}", e.message())),
                }
            };
            let worker_id = r.into_inner().worker_id;
            loop {
                if deadline.is_some_and(|d| Instant::now() >= d) {
                    return Ok::<_, String>(lat);
                }
                let t = Instant::now();
                let r = c
                    .lease(rpc::LeaseRequest {
                        worker_id,
                        wait_ms: 0,
                    })
                    .await
                    .map_err(|e| format!("lease: {}", e.message()))?;
                lat.push(t.elapsed());
                let Some(l) = r.into_inner().lease else {
                    return Ok::<_, String>(lat);
                };
                let result = farm_rpc::wire::task_from_pb(l.task.as_ref())
                    .map_err(|e| format!("task document: {e}"))
                    .and_then(|d| result_for(&d, &keys))?;
                // The simulated task's run time (0: a saturation test).
                if think_ms > 0 {
                    tokio::time::sleep(Duration::from_millis(think_ms)).await;
                }
                c.complete(rpc::CompleteRequest {
                    worker_id,
                    job_id: l.job_id,
                    task_id: l.task_id,
                    lease_id: l.lease_id,
                    result: Some(result),
                })
                .await
                .map_err(|e| format!("complete: {}", e.message()))?;
            }
        }));
    }
    let mut lat: Vec<Duration> = Vec::new();
    for (k, h) in handles.into_iter().enumerate() {
        let worker = h
            .await
            .map_err(|e| LabError::Other(format!("bench worker sim-{k}: {e}")))?;
        lat.extend(worker.map_err(|e| LabError::Other(format!("bench worker sim-{k}: {e}")))?);
    }
    let elapsed = started.elapsed().as_secs_f64();
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let mut status_lat: Vec<Duration> = Vec::new();
    for h in pollers {
        let polled = h
            .await
            .map_err(|e| LabError::Other(format!("status poller: {e}")))?;
        status_lat.extend(polled.map_err(LabError::Other)?);
    }
    status_lat.sort();
    let done = {
        let c = server
            .core
            .lock()
            .map_err(|_| LabError::Other("poisoned".into()))?;
        let mut done = 0;
        for id in &job_ids {
            done += c.status(farm_coordinator::ids::JobId(*id))?.phases[0].done;
        }
        done
    };
    server.stop().await?;
    let _ = std::fs::remove_dir_all(&dir);
    lat.sort();
    Ok(CoordBench {
        workers,
        jobs: job_ids.len(),
        think_ms,
        connections: clients.len(),
        round_trips: done,
        elapsed_s: elapsed,
        round_trips_per_s: done as f64 / elapsed,
        lease_p50_ms: percentile(&lat, 0.50),
        lease_p99_ms: percentile(&lat, 0.99),
        lease_max_ms: lat.last().map_or(0.0, |d| d.as_secs_f64() * 1000.0),
        status_pollers,
        status_calls_per_s: 2.0 * status_lat.len() as f64 / elapsed,
        status_p99_ms: percentile(&status_lat, 0.99),
    })
}

/// A convenience for the CLI.
pub fn run_blocking(load: &CoordLoad) -> Result<CoordBench> {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| LabError::Other(e.to_string()))?;
    rt.block_on(run(load))
}
