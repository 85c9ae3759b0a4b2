//! Starting a coordinator: bind (port 0 in tests), token auth on every RPC of the service, TLS
//! when given a certificate, the standard gRPC health service, a Prometheus `/metrics` endpoint,
//! and a ticker that expires leases even when no worker calls.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::sync::Notify;
use tonic::transport::{Identity, Server, ServerTlsConfig};
use tonic::{Request, Status};
use tracing::{info, warn};

use farm_schemas::pb::rpc::coordinator_server::CoordinatorServer;

use crate::clock::{Clock, SystemClock};
use crate::core::Coordinator;
use crate::error::{CoordError, Result};
use crate::service::Service;

/// Largest gRPC message accepted (label results of big tasks fit; anything larger is refused).
pub const MAX_MESSAGE_BYTES: usize = 16 << 20;

/// Certificate and key files (PEM).
#[derive(Debug, Clone)]
pub struct TlsFiles {
    /// Certificate chain.
    pub cert: PathBuf,
    /// Private key.
    pub key: PathBuf,
}

/// How to run a coordinator.
#[derive(Debug, Clone)]
pub struct ServerConfig {
    /// gRPC address (port 0 picks one).
    pub listen: SocketAddr,
    /// Where the SQLite state lives.
    pub state_dir: PathBuf,
    /// Bearer token every RPC must carry; `None` only on loopback or with `insecure`.
    pub token: Option<String>,
    /// TLS material.
    pub tls: Option<TlsFiles>,
    /// Prometheus address (`None`: no metrics endpoint).
    pub metrics: Option<SocketAddr>,
    /// Allow a non-loopback address without a token.
    pub insecure: bool,
}

/// A running coordinator.
#[derive(Debug)]
pub struct Running {
    /// The gRPC address bound.
    pub addr: SocketAddr,
    /// The metrics address bound.
    pub metrics_addr: Option<SocketAddr>,
    /// Shared state (for in-process callers such as `farm local`).
    pub core: Arc<Mutex<Coordinator>>,
    shutdown: Option<tokio::sync::oneshot::Sender<()>>,
    handle: tokio::task::JoinHandle<std::result::Result<(), tonic::transport::Error>>,
}

impl Running {
    /// Stops serving and waits for the server to end.
    pub async fn stop(mut self) -> Result<()> {
        if let Some(s) = self.shutdown.take() {
            let _ = s.send(());
        }
        match self.handle.await {
            Ok(Ok(())) => Ok(()),
            Ok(Err(e)) => Err(CoordError::Server(e.to_string())),
            Err(e) => Err(CoordError::Server(e.to_string())),
        }
    }
}

/// Checks `authorization: Bearer <token>`.
fn check_token(token: &Option<String>, req: &Request<()>) -> std::result::Result<(), Status> {
    let Some(want) = token else {
        return Ok(());
    };
    let given = req
        .metadata()
        .get("authorization")
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "));
    // Constant-time comparison: the token is a secret.
    match given {
        Some(g)
            if g.len() == want.len()
                && g.bytes()
                    .zip(want.bytes())
                    .fold(0u8, |a, (x, y)| a | (x ^ y))
                    == 0 =>
        {
            Ok(())
        }
        Some(_) => Err(Status::unauthenticated("wrong token")),
        None => Err(Status::unauthenticated(
            "missing authorization: Bearer <token>",
        )),
    }
}

/// Starts a coordinator with the system clock.
pub async fn start(cfg: ServerConfig) -> Result<Running> {
    start_with_clock(cfg, Arc::new(SystemClock::default())).await
}

/// Starts a coordinator.
pub async fn start_with_clock(cfg: ServerConfig, clock: Arc<dyn Clock>) -> Result<Running> {
    if cfg.token.is_none() && !cfg.listen.ip().is_loopback() && !cfg.insecure {
        return Err(CoordError::Server(format!(
            "refusing to listen on {} without a token: set a token (FARM_TOKEN / --token-file) or pass --insecure",
            cfg.listen
        )));
    }
    let core = Coordinator::open(&cfg.state_dir, clock)?;
    let core = Arc::new(Mutex::new(core));
    let notify = Arc::new(Notify::new());
    let listener = tokio::net::TcpListener::bind(cfg.listen)
        .await
        .map_err(|e| CoordError::Server(format!("cannot bind {}: {e}", cfg.listen)))?;
    let addr = listener
        .local_addr()
        .map_err(|e| CoordError::Server(e.to_string()))?;

    let token = cfg.token.clone();
    let server = CoordinatorServer::new(Service::new(core.clone(), notify.clone()))
        .max_decoding_message_size(MAX_MESSAGE_BYTES)
        .max_encoding_message_size(MAX_MESSAGE_BYTES);
    let svc =
        tonic::service::interceptor::InterceptedService::new(server, move |req: Request<()>| {
            check_token(&token, &req)?;
            Ok(req)
        });
    let (reporter, health) = tonic_health::server::health_reporter();
    reporter.set_serving::<CoordinatorServer<Service>>().await;

    let mut builder = Server::builder();
    if let Some(tls) = &cfg.tls {
        let read = |p: &PathBuf| {
            std::fs::read(p).map_err(|e| CoordError::Server(format!("{}: {e}", p.display())))
        };
        let identity = Identity::from_pem(read(&tls.cert)?, read(&tls.key)?);
        builder = builder
            .tls_config(ServerTlsConfig::new().identity(identity))
            .map_err(|e| CoordError::Server(format!("tls: {e}")))?;
    }
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    // No Nagle: a lease round trip is two small messages; with Nagle and delayed ACKs each
    // waits ≈ 40 ms (measured: 16 saturating workers, 361 → see docs/benchmarks.md).
    let incoming = tonic::transport::server::TcpIncoming::from(listener).with_nodelay(Some(true));
    let router = builder.add_service(health).add_service(svc);
    let handle = tokio::spawn(async move {
        router
            .serve_with_incoming_shutdown(incoming, async {
                let _ = rx.await;
            })
            .await
    });

    // Lease expiry does not wait for a worker to ask.
    {
        let core = core.clone();
        let notify = notify.clone();
        tokio::spawn(async move {
            loop {
                tokio::time::sleep(Duration::from_millis(200)).await;
                let Ok(mut c) = core.lock() else { return };
                let before = c.counters.expired;
                if let Err(e) = c.tick() {
                    warn!(error = %e, "tick failed");
                }
                if c.counters.expired != before {
                    notify.notify_waiters();
                }
            }
        });
    }

    let metrics_addr = match cfg.metrics {
        Some(a) => Some(serve_metrics(a, core.clone()).await?),
        None => None,
    };
    info!(%addr, tls = cfg.tls.is_some(), auth = cfg.token.is_some(), "coordinator listening");
    Ok(Running {
        addr,
        metrics_addr,
        core,
        shutdown: Some(tx),
        handle,
    })
}

/// Prometheus text exposition of the counters and per-job gauges.
pub fn metrics_text(c: &Coordinator) -> String {
    let k = &c.counters;
    let mut s = String::new();
    let mut counter = |name: &str, help: &str, v: u64| {
        s.push_str(&format!(
            "# HELP farm_{name} {help}\n# TYPE farm_{name} counter\nfarm_{name} {v}\n"
        ));
    };
    counter("leases_total", "Leases granted.", k.leases);
    counter(
        "completions_total",
        "Task completions committed.",
        k.completed,
    );
    counter(
        "completions_refused_total",
        "Completions refused (stale lease or bad result).",
        k.refused,
    );
    counter(
        "task_failures_total",
        "Task failures reported by workers.",
        k.failures,
    );
    counter("leases_expired_total", "Leases that expired.", k.expired);
    counter(
        "environment_failures_total",
        "Failures of a worker's machine (disk full, read-only, I/O error); retried, not counted toward quarantine.",
        k.environment_failures,
    );
    counter(
        "leases_handed_back_total",
        "Leases handed back by stopping workers.",
        k.handed_back,
    );
    counter(
        "tasks_quarantined_total",
        "Tasks quarantined after repeated failures.",
        k.quarantined,
    );
    counter(
        "workers_registered_total",
        "Worker registrations.",
        k.registered,
    );
    counter(
        "registrations_refused_total",
        "Registrations refused (protocol version).",
        k.refused_registrations,
    );
    s.push_str("# HELP farm_generation Coordinator restarts on this state.\n# TYPE farm_generation gauge\n");
    s.push_str(&format!("farm_generation {}\n", c.generation()));
    s.push_str("# HELP farm_tasks Tasks by job and state.\n# TYPE farm_tasks gauge\n");
    for (job, state, pending, leased, done, q) in c.gauges() {
        for (st, v) in [
            ("pending", pending),
            ("leased", leased),
            ("done", done),
            ("quarantined", q),
        ] {
            s.push_str(&format!(
                "farm_tasks{{job=\"{job}\",job_state=\"{state}\",state=\"{st}\"}} {v}\n"
            ));
        }
    }
    s
}

async fn serve_metrics(addr: SocketAddr, core: Arc<Mutex<Coordinator>>) -> Result<SocketAddr> {
    let listener = tokio::net::TcpListener::bind(addr)
        .await
        .map_err(|e| CoordError::Server(format!("cannot bind metrics {addr}: {e}")))?;
    let bound = listener
        .local_addr()
        .map_err(|e| CoordError::Server(e.to_string()))?;
    tokio::spawn(async move {
        loop {
            let Ok((mut sock, _)) = listener.accept().await else {
                continue;
            };
            let core = core.clone();
            tokio::spawn(async move {
                let mut buf = [0u8; 1024];
                let n = tokio::time::timeout(Duration::from_secs(5), sock.read(&mut buf))
                    .await
                    .ok()
                    .and_then(|r| r.ok())
                    .unwrap_or(0);
                let req = String::from_utf8_lossy(&buf[..n]);
                let (status, body) = if req.starts_with("GET /metrics") {
                    let body = core.lock().map(|c| metrics_text(&c)).unwrap_or_default();
                    ("200 OK", body)
                } else {
                    ("404 Not Found", "try /metrics\n".to_string())
                };
                let resp = format!(
                    "HTTP/1.1 {status}\r\ncontent-type: text/plain; version=0.0.4\r\ncontent-length: {}\r\nconnection: close\r\n\r\n{body}",
                    body.len()
                );
                let _ = sock.write_all(resp.as_bytes()).await;
            });
        }
    });
    Ok(bound)
}
