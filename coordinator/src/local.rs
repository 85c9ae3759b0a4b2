//! `farm local`: a coordinator in this process and N worker processes on this machine, talking
//! real gRPC over loopback with a fresh token; progress through a callback; on a stop request
//! (Ctrl-C) the workers hand their leases back and the job can be resumed from the state directory (`<out>/.farm` by default).

use farm_rpc::view::{JobStateName, StatusView};
use std::path::PathBuf;
use std::process::Stdio;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tokio::process::{Child, Command};
use tracing::{info, warn};

use farm_dataset::{Location, Manifest, Store};

use crate::core::{Admission, Coordinator};
use crate::error::{CoordError, Result};
use crate::ids::{random_u64, JobId};
use crate::job::Job;
use crate::output::check_output;
use crate::server::{start, ServerConfig, Tokens};
use farm_plan::ResolvedSpec;

/// Worker restarts after which a local job gives up (a crash loop, not a poison scene: each
/// poison scene costs at most `max_failures` restarts).
const MAX_RESTARTS: usize = 64;

/// How to run a local job.
#[derive(Debug, Clone)]
pub struct LocalConfig {
    /// The job.
    pub spec: ResolvedSpec,
    /// Worker processes.
    pub workers: usize,
    /// Threads per worker for label tasks.
    pub threads: usize,
    /// Continue the unfinished job recorded in the state directory.
    pub resume: bool,
    /// The coordinator's state and the worker logs; `None`: [`default_state_dir`].
    pub state_dir: Option<PathBuf>,
    /// The `farm` executable the workers run (`farm worker ...`).
    pub exe: PathBuf,
}

/// How a local job ended.
#[derive(Debug)]
pub enum LocalOutcome {
    /// The dataset is complete.
    Finished {
        /// Its manifest.
        manifest: Box<Manifest>,
        /// Wall time.
        elapsed: Duration,
        /// Seconds per phase.
        phases: Vec<(String, f64)>,
    },
    /// Stopped on request; resumable.
    Interrupted,
    /// The dataset was published without the data of quarantined tasks.
    Incomplete {
        /// Its manifest (its `quarantined` list names them).
        manifest: Box<Manifest>,
        /// Wall time.
        elapsed: Duration,
        /// Seconds per phase.
        phases: Vec<(String, f64)>,
    },
    /// Stopped on request; resumable.
    Cancelled,
    /// The job failed.
    Failed(String),
}

/// `<out>/.farm` for a local output; for an object-store one (where SQLite cannot live),
/// `.farm-state/<scheme>/<bucket>/<prefix>` under the current directory.
pub fn default_state_dir(out: &Location) -> PathBuf {
    match out {
        Location::Local(p) => p.join(".farm"),
        Location::Object { .. } => {
            let shown = out.to_string().replace("://", "/");
            PathBuf::from(".farm-state").join(shown)
        }
    }
}

fn lock(c: &Arc<Mutex<Coordinator>>) -> Result<std::sync::MutexGuard<'_, Coordinator>> {
    c.lock()
        .map_err(|_| CoordError::Server("coordinator state poisoned".into()))
}

/// 128 bits from the operating system's random source, as hex; its failure is an error (a
/// guessable token would let any local user drive the job).
fn random_token() -> Result<String> {
    Ok(format!("{:016x}{:016x}", random_u64()?, random_u64()?))
}

fn terminate(children: &mut [Child]) {
    for c in children.iter_mut() {
        if let Some(pid) = c.id() {
            // SIGTERM: a worker hands its lease back and exits.
            unsafe_kill(pid as i32);
        }
    }
}

#[allow(unsafe_code)]
fn unsafe_kill(pid: i32) {
    // SAFETY: kill(2) with a child's pid and SIGTERM has no memory effects on this process.
    unsafe {
        libc::kill(pid, libc::SIGTERM);
    }
}

/// Runs the job; `progress` sees the status about four times a second; the job stops cleanly
/// when `stop` resolves.
pub async fn run_local(
    cfg: LocalConfig,
    mut progress: impl FnMut(&StatusView),
    stop: impl std::future::Future<Output = ()>,
) -> Result<LocalOutcome> {
    let started = Instant::now();
    check_output(&cfg.spec)?;
    let state_dir = cfg
        .state_dir
        .clone()
        .unwrap_or_else(|| default_state_dir(&cfg.spec.out));
    std::fs::create_dir_all(&state_dir).map_err(CoordError::io(&state_dir))?;
    let worker_token = random_token()?;
    let mut server_cfg = ServerConfig::local(state_dir.clone(), vec![cfg.spec.out.clone()]);
    server_cfg.tokens = Tokens::new(random_token()?, worker_token.clone())?;
    let server = start(server_cfg).await?;
    let core: Arc<Mutex<Coordinator>> = server.core.clone();
    // The output was checked above; admitted, built and committed as the gRPC Submit does it,
    // with no second probe and no build under the lock.
    let submitted = (|| -> Result<(JobId, bool)> {
        let roots = lock(&core)?.roots().clone();
        let mut spec = cfg.spec.clone();
        spec.out = roots.admit(&spec.out)?;
        let admission = lock(&core)?.prepare_submit(spec, cfg.resume)?;
        match admission {
            Admission::Resume(id) => Ok((id, true)),
            Admission::New(spec) => {
                let now = lock(&core)?.now_ms();
                let job = Job::new(*spec, 1, now)?;
                lock(&core)?.commit_submit(job, cfg.resume)
            }
        }
    })();
    server.executor.spawn_pending();
    let (job, resumed) = match submitted {
        Ok(x) => x,
        Err(CoordError::Spec { field, message, .. })
            if field == "out" && message.contains("unfinished") =>
        {
            server.stop().await?;
            return Err(CoordError::Spec {
                path: "--out".into(),
                field: "out".into(),
                message: format!("{message}: pass --resume"),
            });
        }
        Err(e) => {
            server.stop().await?;
            return Err(e);
        }
    };
    info!(job = job.0, resumed, addr = %server.addr, "local job");
    let endpoint = format!("http://{}", server.addr);
    let spawn = |k: usize| -> Result<Child> {
        let log_path = state_dir.join(format!("worker-{k}.log"));
        // Appended: a restarted worker's log follows the one that crashed.
        let log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&log_path)
            .map_err(CoordError::io(&log_path))?;
        Command::new(&cfg.exe)
            .args([
                "worker",
                "--coordinator",
                &endpoint,
                "--threads",
                &cfg.threads.max(1).to_string(),
                "--name",
                &format!("local-{k}"),
            ])
            .env("FARM_WORKER_TOKEN", &worker_token)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(log)
            .kill_on_drop(true)
            .spawn()
            .map_err(|e| CoordError::Server(format!("cannot start {}: {e}", cfg.exe.display())))
    };
    let mut children = Vec::new();
    for k in 0..cfg.workers.max(1) {
        children.push(spawn(k)?);
    }
    tokio::pin!(stop);
    let mut interrupted = false;
    let mut restarts = 0usize;
    let final_state = loop {
        let v = lock(&core)?.status(job)?;
        progress(&v);
        if v.is_over() {
            break v;
        }
        // A worker that died (a crash in a native library, the OOM killer) is restarted, as
        // a Deployment would: its lease expires and counts against the task, so a scene that
        // crashes every worker ends quarantined instead of stalling the job.
        for (k, child) in children.iter_mut().enumerate() {
            if let Ok(Some(status)) = child.try_wait() {
                if restarts >= MAX_RESTARTS {
                    return Err(CoordError::Server(format!(
                        "workers crashed {restarts} times; see {}",
                        state_dir.display()
                    )));
                }
                restarts += 1;
                warn!(worker = k, %status, restarts, "worker exited; restarting it");
                *child = spawn(k)?;
            }
        }
        tokio::select! {
            _ = tokio::time::sleep(Duration::from_millis(250)) => {}
            _ = &mut stop => { interrupted = true; break v; }
        }
    };
    terminate(&mut children);
    for c in children.iter_mut() {
        let _ = tokio::time::timeout(Duration::from_secs(20), c.wait()).await;
        let _ = c.start_kill();
    }
    let phases = {
        let v = lock(&core)?.status(job)?;
        v.phases
            .iter()
            .map(|p| (p.name.clone(), p.elapsed_s))
            .collect()
    };
    server.stop().await?;
    if interrupted {
        return Ok(LocalOutcome::Interrupted);
    }
    let manifest = || -> Result<Box<Manifest>> {
        Ok(Box::new(Manifest::read_from(&Store::open(&cfg.spec.out)?)?))
    };
    match final_state.state {
        JobStateName::Finished => Ok(LocalOutcome::Finished {
            manifest: manifest()?,
            elapsed: started.elapsed(),
            phases,
        }),
        JobStateName::Incomplete => Ok(LocalOutcome::Incomplete {
            manifest: manifest()?,
            elapsed: started.elapsed(),
            phases,
        }),
        JobStateName::Cancelled => Ok(LocalOutcome::Cancelled),
        _ => Ok(LocalOutcome::Failed(final_state.error)),
    }
}
