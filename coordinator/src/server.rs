//! Starting a coordinator: bind (port 0 in tests), two bearer tokens (operator, worker) checked
//! on every RPC of the service, TLS when given a certificate, the standard gRPC health service
//! (NOT_SERVING once the state is poisoned or the ticker stopped), a Prometheus `/metrics`
//! endpoint and the console (`crate::console`) on loopback unless asked otherwise, and a ticker that expires leases even when no
//! worker calls and runs the effects the state machine asks for.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use tokio::sync::Notify;
use tonic::transport::{Identity, Server, ServerTlsConfig};
use tonic::{Request, Status};
use tracing::{info, warn};

use farm_schemas::pb::rpc::coordinator_server::CoordinatorServer;

use crate::clock::{Clock, SystemClock};
use crate::core::{Coordinator, Limits};
use crate::error::{CoordError, Result};
use crate::metrics::Metrics;
use crate::roots::AllowedRoots;
use crate::service::{Executor, Role, Service};
use crate::tokens::Access;

use farm_rpc::client::{KEEPALIVE_INTERVAL, KEEPALIVE_TIMEOUT, MAX_MESSAGE_BYTES};

/// Certificate and key files (PEM).
#[derive(Debug, Clone)]
pub struct TlsFiles {
    /// Certificate chain.
    pub cert: PathBuf,
    /// Private key.
    pub key: PathBuf,
}

pub use crate::tokens::Tokens;

/// How to run a coordinator.
#[derive(Debug, Clone)]
pub struct ServerConfig {
    /// gRPC address (port 0 picks one).
    pub listen: SocketAddr,
    /// Where the SQLite state lives.
    pub state_dir: PathBuf,
    /// Bearer tokens; none only on loopback or with `insecure`.
    pub tokens: Tokens,
    /// TLS material.
    pub tls: Option<TlsFiles>,
    /// Prometheus address (`None`: no metrics endpoint).
    pub metrics: Option<SocketAddr>,
    /// Serve metrics on a non-loopback address.
    pub metrics_public: bool,
    /// The console's own address (`None`: only at `/console` on the metrics listener).
    pub console: Option<SocketAddr>,
    /// Serve the console on a non-loopback address (it needs tokens there).
    pub console_public: bool,
    /// Allow a non-loopback address without tokens.
    pub insecure: bool,
    /// Where jobs may write (`--allow-out`).
    pub allow_out: Vec<farm_dataset::Location>,
    /// Admission limits.
    pub limits: Limits,
}

impl ServerConfig {
    /// Loopback on a free port, no tokens, no metrics, outputs under `allow_out`: what tests
    /// and `farm local` start from.
    pub fn local(state_dir: PathBuf, allow_out: Vec<farm_dataset::Location>) -> Self {
        ServerConfig {
            listen: SocketAddr::from(([127, 0, 0, 1], 0)),
            state_dir,
            tokens: Tokens::none(),
            tls: None,
            metrics: None,
            metrics_public: false,
            console: None,
            console_public: false,
            insecure: false,
            allow_out,
            limits: Limits::default(),
        }
    }
}

/// A running coordinator.
#[derive(Debug)]
pub struct Running {
    /// The gRPC address bound.
    pub addr: SocketAddr,
    /// The metrics address bound.
    pub metrics_addr: Option<SocketAddr>,
    /// The console's own address bound (`--console`).
    pub console_addr: Option<SocketAddr>,
    /// Whether `/console` is served on the metrics listener too.
    pub console_on_metrics: bool,
    /// Shared state (for in-process callers such as `farm local`).
    pub core: Arc<Mutex<Coordinator>>,
    /// The metrics (readable without the lock).
    pub metrics: Arc<Metrics>,
    /// Runs effects left by in-process calls (`farm local`'s submit).
    pub executor: Executor,
    shutdown: Option<tokio::sync::oneshot::Sender<()>>,
    handle: tokio::task::JoinHandle<std::result::Result<(), tonic::transport::Error>>,
}

impl Running {
    /// Stops serving and waits for the server to end: in-flight calls get [`STOP_GRACE`] to
    /// finish, then the rest are dropped (what they committed is in SQLite; their workers
    /// retry against the next coordinator).
    pub async fn stop(mut self) -> Result<()> {
        if let Some(s) = self.shutdown.take() {
            let _ = s.send(());
        }
        match tokio::time::timeout(STOP_GRACE, &mut self.handle).await {
            Ok(Ok(Ok(()))) => Ok(()),
            Ok(Ok(Err(e))) => Err(CoordError::Server(e.to_string())),
            Ok(Err(e)) => Err(CoordError::Server(e.to_string())),
            Err(_) => {
                warn!(
                    grace_s = STOP_GRACE.as_secs(),
                    "calls still open at shutdown; dropped"
                );
                self.handle.abort();
                Ok(())
            }
        }
    }
}

/// Checks `authorization: Bearer <token>` and tells the handlers which role it grants.
fn check_token(
    tokens: &Tokens,
    metrics: &Metrics,
    mut req: Request<()>,
) -> std::result::Result<Request<()>, Status> {
    if !tokens.is_set() {
        req.extensions_mut().insert(Role::Any);
        return Ok(req);
    }
    let given = req
        .metadata()
        .get("authorization")
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "));
    let role = match given.map(|g| tokens.classify(g)) {
        Some(Access::Operator) => Role::Operator,
        Some(Access::Worker) => Role::Worker,
        Some(_) => {
            metrics.refuse("auth", "wrong_token");
            return Err(Status::unauthenticated("wrong token"));
        }
        None => {
            metrics.refuse("auth", "no_token");
            return Err(Status::unauthenticated(
                "missing authorization: Bearer <token>",
            ));
        }
    };
    req.extensions_mut().insert(role);
    Ok(req)
}

/// Starts a coordinator with the system clock.
pub async fn start(cfg: ServerConfig) -> Result<Running> {
    start_with_clock(cfg, Arc::new(SystemClock::default())).await
}

/// Starts a coordinator.
pub async fn start_with_clock(cfg: ServerConfig, clock: Arc<dyn Clock>) -> Result<Running> {
    cfg.tokens.check()?;
    crate::failpoint::check_env()?;
    if !cfg.tokens.is_set() && !cfg.listen.ip().is_loopback() && !cfg.insecure {
        return Err(CoordError::Server(format!(
            "refusing to listen on {} without tokens: give --operator-token-file and --worker-token-file, or pass --insecure",
            cfg.listen
        )));
    }
    if let Some(m) = cfg.metrics {
        if !m.ip().is_loopback() && !cfg.metrics_public {
            return Err(CoordError::Server(format!(
                "metrics on {m} would be readable by anyone who reaches it: use a loopback address, or pass --metrics-public"
            )));
        }
    }
    if let Some(c) = cfg.console {
        if !c.ip().is_loopback() && !cfg.console_public {
            return Err(CoordError::Server(format!(
                "the console on {c} would be reachable off this host: use a loopback address (and an ssh tunnel or a TLS proxy), or pass --console-public"
            )));
        }
        if !c.ip().is_loopback() && !cfg.tokens.is_set() {
            return Err(CoordError::Server(format!(
                "the console on {c} needs tokens: give --operator-token-file and --worker-token-file"
            )));
        }
    }
    let roots = AllowedRoots::new(&cfg.allow_out)?;
    if roots.is_empty() {
        warn!("no --allow-out given: every submission will be refused");
    }
    let core = Coordinator::open(&cfg.state_dir, clock.clone(), cfg.limits.clone(), roots)?;
    let metrics = core.metrics.clone();
    let core = Arc::new(Mutex::new(core));
    let notify = Arc::new(Notify::new());
    let executor = Executor::new(core.clone(), notify.clone());
    let listener = tokio::net::TcpListener::bind(cfg.listen)
        .await
        .map_err(|e| CoordError::Server(format!("cannot bind {}: {e}", cfg.listen)))?;
    let addr = listener
        .local_addr()
        .map_err(|e| CoordError::Server(e.to_string()))?;

    let tokens = cfg.tokens.clone();
    let server =
        CoordinatorServer::new(Service::new(core.clone(), notify.clone(), metrics.clone()))
            .max_decoding_message_size(MAX_MESSAGE_BYTES)
            .max_encoding_message_size(MAX_MESSAGE_BYTES);
    let auth_metrics = metrics.clone();
    let svc =
        tonic::service::interceptor::InterceptedService::new(server, move |req: Request<()>| {
            check_token(&tokens, &auth_metrics, req)
        });
    let (reporter, health) = tonic_health::server::health_reporter();
    reporter.set_serving::<CoordinatorServer<Service>>().await;

    // Connections whose client vanished (a partition, a lost node) are found by their
    // unanswered pings and closed, rather than held open until shutdown.
    let mut builder = Server::builder()
        .http2_keepalive_interval(Some(KEEPALIVE_INTERVAL))
        .http2_keepalive_timeout(Some(KEEPALIVE_TIMEOUT))
        .tcp_keepalive(Some(KEEPALIVE_INTERVAL));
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
    // No Nagle: a lease round trip is two small messages, and with Nagle and delayed ACKs
    // each waits for the peer's ACK timer (docs/benchmarks.md "The coordinator").
    let incoming = BackoffIncoming::new(
        tonic::transport::server::TcpIncoming::from(listener).with_nodelay(Some(true)),
    );
    let router = builder.add_service(health).add_service(svc);
    let handle = tokio::spawn(async move {
        router
            .serve_with_incoming_shutdown(incoming, async {
                let _ = rx.await;
            })
            .await
    });

    // Lease expiry and retries of final files do not wait for a worker to ask.
    let last_tick = Arc::new(AtomicU64::new(clock.now_ms()));
    {
        let core = core.clone();
        let notify = notify.clone();
        let executor = executor.clone();
        let last_tick = last_tick.clone();
        let clock = clock.clone();
        tokio::spawn(async move {
            loop {
                tokio::time::sleep(TICK).await;
                let effects = {
                    let Ok(mut c) = core.lock() else { return };
                    if let Err(e) = c.tick() {
                        warn!(error = %e, "tick failed");
                    }
                    c.take_effects()
                };
                last_tick.store(clock.now_ms(), Ordering::Relaxed);
                executor.spawn(effects);
                notify.notify_waiters();
            }
        });
    }
    // Health says whether the state machine works, not whether the socket is open: a
    // poisoned lock or a stalled ticker turn it NOT_SERVING, so an orchestrator restarts us.
    {
        let core = core.clone();
        let clock = clock.clone();
        tokio::spawn(async move {
            loop {
                tokio::time::sleep(Duration::from_millis(500)).await;
                let stalled = clock
                    .now_ms()
                    .saturating_sub(last_tick.load(Ordering::Relaxed))
                    > TICK_STALL_MS;
                if core.is_poisoned() || stalled {
                    warn!(
                        poisoned = core.is_poisoned(),
                        stalled, "coordinator unhealthy"
                    );
                    reporter
                        .set_not_serving::<CoordinatorServer<Service>>()
                        .await;
                    reporter
                        .set_service_status("", tonic_health::ServingStatus::NotServing)
                        .await;
                    return;
                }
            }
        });
    }

    let console = crate::console::Console::new(
        core.clone(),
        metrics.clone(),
        clock.clone(),
        cfg.tokens.clone(),
    );
    // The console rides on the metrics listener where that is private (loopback), or public
    // by the same two choices a public --console needs (tokens and --console-public); a
    // public metrics port otherwise serves /metrics alone.
    let console_on_metrics = cfg
        .metrics
        .is_some_and(|m| m.ip().is_loopback() || (cfg.tokens.is_set() && cfg.console_public));
    let metrics_addr = match cfg.metrics {
        Some(a) => {
            let router = crate::console::router(
                metrics.clone(),
                console_on_metrics.then(|| console.clone()),
            );
            Some(crate::console::http::serve(a, router, "metrics").await?)
        }
        None => None,
    };
    let console_addr = match cfg.console {
        Some(a) => {
            let router = crate::console::router(metrics.clone(), Some(console.clone()));
            Some(crate::console::http::serve(a, router, "console").await?)
        }
        None => None,
    };
    executor.spawn_pending();
    info!(%addr, tls = cfg.tls.is_some(), auth = cfg.tokens.is_set(), "coordinator listening");
    Ok(Running {
        addr,
        metrics_addr,
        console_addr,
        console_on_metrics,
        core,
        metrics,
        executor,
        shutdown: Some(tx),
        handle,
    })
}

/// The ticker's period.
const TICK: Duration = Duration::from_millis(200);
/// How long `stop` lets in-flight calls finish: under the 30 s a container runtime waits
/// between SIGTERM and SIGKILL (deploy/compose.yaml's grace period).
pub const STOP_GRACE: Duration = Duration::from_secs(5);
/// A ticker silent this long (ms) means the state machine is stuck: health goes NOT_SERVING.
const TICK_STALL_MS: u64 = 10_000;

/// Accepted gRPC connections, pausing after an accept error: tonic retries a failed accept at
/// once, so with descriptors exhausted (EMFILE) its loop spins a core until they free up.
struct BackoffIncoming {
    inner: tonic::transport::server::TcpIncoming,
    sleep: Option<std::pin::Pin<Box<tokio::time::Sleep>>>,
    pause: Duration,
}

impl BackoffIncoming {
    fn new(inner: tonic::transport::server::TcpIncoming) -> Self {
        BackoffIncoming {
            inner,
            sleep: None,
            pause: ACCEPT_PAUSE_MIN,
        }
    }
}

/// First pause after an accept error; doubled on each further one, up to [`ACCEPT_PAUSE_MAX`].
const ACCEPT_PAUSE_MIN: Duration = Duration::from_millis(10);
/// Longest pause after accept errors.
const ACCEPT_PAUSE_MAX: Duration = Duration::from_secs(1);

impl tokio_stream::Stream for BackoffIncoming {
    type Item = std::io::Result<tokio::net::TcpStream>;

    fn poll_next(
        mut self: std::pin::Pin<&mut Self>,
        cx: &mut std::task::Context<'_>,
    ) -> std::task::Poll<Option<Self::Item>> {
        use std::task::Poll;
        loop {
            if let Some(sleep) = self.sleep.as_mut() {
                if std::future::Future::poll(sleep.as_mut(), cx).is_pending() {
                    return Poll::Pending;
                }
                self.sleep = None;
            }
            match std::pin::Pin::new(&mut self.inner).poll_next(cx) {
                Poll::Ready(Some(Err(e))) => {
                    let pause = self.pause;
                    warn!(error = %e, pause_ms = pause.as_millis() as u64, "grpc accept failed; backing off");
                    self.pause = (pause * 2).min(ACCEPT_PAUSE_MAX);
                    self.sleep = Some(Box::pin(tokio::time::sleep(pause)));
                }
                Poll::Ready(Some(Ok(s))) => {
                    self.pause = ACCEPT_PAUSE_MIN;
                    return Poll::Ready(Some(Ok(s)));
                }
                other => return other,
            }
        }
    }
}
