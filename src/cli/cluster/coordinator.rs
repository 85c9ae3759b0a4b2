//! `farm coordinator`: serve the job service until SIGINT or SIGTERM.

use std::net::SocketAddr;
use std::path::PathBuf;

use clap::Args;

use farm_coordinator::core::Limits;
use farm_coordinator::server::{start, ServerConfig, TlsFiles, Tokens};
use farm_dataset::Location;

use super::super::InputError;
use super::{runtime, shutdown_signal, token, Role};

/// Arguments of `farm coordinator`.
#[derive(Debug, Args)]
pub struct CoordinatorArgs {
    /// gRPC address.
    #[arg(long, default_value = "127.0.0.1:7070")]
    listen: SocketAddr,
    /// Directory of the durable state (SQLite).
    #[arg(long, value_name = "DIR", default_value = "farm-state")]
    state: PathBuf,
    /// Prometheus /metrics address (loopback unless --metrics-public).
    #[arg(long)]
    metrics: Option<SocketAddr>,
    /// Serve /metrics on a non-loopback address (it carries no credentials check).
    #[arg(long)]
    metrics_public: bool,
    /// The web console's own address (loopback unless --console-public); it is also at
    /// /console on the --metrics listener when that is loopback (or, with tokens,
    /// --console-public is given).
    #[arg(long, value_name = "ADDR")]
    console: Option<SocketAddr>,
    /// Serve the console on a non-loopback address (it needs tokens; put TLS in front of it,
    /// since the login form carries the operator token).
    #[arg(long)]
    console_public: bool,
    /// File holding the operator token: submit, cancel, status (default: $FARM_OPERATOR_TOKEN).
    #[arg(long, value_name = "FILE")]
    operator_token_file: Option<PathBuf>,
    /// File holding the worker token: register, lease, heartbeat, complete, fail (default:
    /// $FARM_WORKER_TOKEN).
    #[arg(long, value_name = "FILE")]
    worker_token_file: Option<PathBuf>,
    /// A directory or s3://bucket/prefix, gs://bucket/prefix jobs may write under
    /// (repeatable; a job whose `out` falls under none is refused).
    #[arg(long = "allow-out", value_name = "DIR|URL")]
    allow_out: Vec<String>,
    /// Most scenes one job may ask for.
    #[arg(long, default_value_t = farm_coordinator::core::DEFAULT_MAX_SCENES_PER_JOB)]
    max_scenes_per_job: u64,
    /// Most jobs running at once.
    #[arg(long, default_value_t = 32)]
    max_running_jobs: usize,
    /// Memory the running jobs may hold together (MiB, by each job's admission estimate: about
    /// 140 B per scene, 4 KiB for a physics-only job); the default fits a 2 GiB pod.
    #[arg(long, value_name = "MIB", default_value_t = farm_coordinator::core::DEFAULT_MEMORY_BUDGET_MIB)]
    memory_budget_mib: u64,
    /// Most workers registered at once (silent ones are forgotten after a minute).
    #[arg(long, default_value_t = 10_000)]
    max_workers: usize,
    /// Most leases one worker holds at once (0: twice the threads it registered with).
    #[arg(long, default_value_t = 0)]
    max_leases_per_worker: u32,
    /// Longest one attempt may hold its lease, heartbeats or not (seconds); past it the task
    /// is retried as a failure.
    #[arg(long, value_name = "S", default_value_t = 6 * 3600)]
    max_attempt_s: u64,
    /// TLS certificate chain (PEM); with --tls-key.
    #[arg(long, requires = "tls_key")]
    tls_cert: Option<PathBuf>,
    /// TLS private key (PEM).
    #[arg(long, requires = "tls_cert")]
    tls_key: Option<PathBuf>,
    /// Allow a non-loopback address without tokens.
    #[arg(long)]
    insecure: bool,
}

/// Runs `farm coordinator` until SIGINT or SIGTERM.
pub fn coordinator(args: CoordinatorArgs) -> anyhow::Result<()> {
    let operator = token(&args.operator_token_file, Role::Operator.env())?;
    let worker = token(&args.worker_token_file, Role::Worker.env())?;
    let tokens = match (operator, worker) {
        (None, None) => Tokens::none(),
        (Some(o), Some(w)) => Tokens::new(o, w).map_err(|e| InputError(e.to_string()))?,
        _ => {
            return Err(InputError(
                "give both --operator-token-file and --worker-token-file (or FARM_OPERATOR_TOKEN and FARM_WORKER_TOKEN), or neither".into(),
            )
            .into())
        }
    };
    let allow_out = args
        .allow_out
        .iter()
        .map(|a| Location::parse(a).map_err(|e| InputError(format!("--allow-out: {e}"))))
        .collect::<Result<Vec<_>, _>>()?;
    if allow_out.is_empty() {
        return Err(InputError(
            "--allow-out DIR|s3://bucket/prefix: give at least one output root jobs may write under".into(),
        )
        .into());
    }
    let cfg = ServerConfig {
        listen: args.listen,
        state_dir: args.state,
        tokens,
        tls: match (args.tls_cert, args.tls_key) {
            (Some(cert), Some(key)) => Some(TlsFiles { cert, key }),
            _ => None,
        },
        metrics: args.metrics,
        metrics_public: args.metrics_public,
        console: args.console,
        console_public: args.console_public,
        insecure: args.insecure,
        allow_out,
        limits: Limits {
            max_scenes_per_job: args.max_scenes_per_job,
            max_running_jobs: args.max_running_jobs,
            memory_budget: args.memory_budget_mib.saturating_mul(1 << 20),
            max_workers: args.max_workers,
            max_leases_per_worker: args.max_leases_per_worker,
            max_attempt_ms: args.max_attempt_s.saturating_mul(1000),
        },
    };
    runtime()?.block_on(async move {
        let server = start(cfg).await?;
        eprintln!("coordinator listening on {}", server.addr);
        if let Some(m) = server.metrics_addr {
            eprintln!("metrics on http://{m}/metrics");
            if server.console_on_metrics {
                eprintln!("console on http://{m}/console");
            }
        }
        if let Some(c) = server.console_addr {
            eprintln!("console on http://{c}/console");
        }
        shutdown_signal().await;
        server.stop().await?;
        Ok(())
    })
}
