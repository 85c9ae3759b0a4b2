//! `farm coordinator`, `farm worker`, `farm submit`, `farm status`, `farm cancel` and
//! `farm local`, one file each: typed arguments, a tokio runtime, and calls into
//! `farm-coordinator`. What they share (the runtime, tokens, how to reach a coordinator,
//! progress bars) is here.

mod cancel;
mod coordinator;
mod local;
mod status;
mod submit;
mod worker;

pub use cancel::{cancel, CancelArgs};
pub use coordinator::{coordinator, CoordinatorArgs};
pub use local::{local, LocalArgs};
pub use status::{status, StatusArgs};
pub use submit::{submit, SubmitArgs};
pub use worker::{worker, WorkerArgs};

use std::path::PathBuf;

use clap::Args;
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};

use farm_rpc::client::ClientConfig;
use farm_rpc::view::StatusView;

use super::InputError;

fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?)
}

/// A token from `file`, else from the environment variable `env` (never a command-line value:
/// it would show in `ps`). An empty token is an error, not "no token".
fn token(file: &Option<PathBuf>, env: &str) -> anyhow::Result<Option<String>> {
    if let Some(f) = file {
        let t = std::fs::read_to_string(f).map_err(|e| anyhow::anyhow!("{}: {e}", f.display()))?;
        let t = t.trim().to_string();
        if t.is_empty() {
            return Err(InputError(format!("{}: the token file is empty", f.display())).into());
        }
        return Ok(Some(t));
    }
    match std::env::var(env) {
        Ok(t) if t.trim().is_empty() => Err(InputError(format!("${env} is set but empty")).into()),
        Ok(t) => Ok(Some(t.trim().to_string())),
        Err(_) => Ok(None),
    }
}

/// Which credential a client presents.
#[derive(Debug, Clone, Copy)]
enum Role {
    Operator,
    Worker,
}

impl Role {
    fn env(self) -> &'static str {
        match self {
            Role::Operator => "FARM_OPERATOR_TOKEN",
            Role::Worker => "FARM_WORKER_TOKEN",
        }
    }
}

/// How to reach a coordinator.
#[derive(Debug, Args)]
pub struct Connect {
    /// Coordinator address, e.g. http://10.0.0.5:7070 (https:// with --ca).
    #[arg(
        long,
        env = "FARM_COORDINATOR",
        default_value = "http://127.0.0.1:7070"
    )]
    coordinator: String,
    /// File holding the bearer token (default: $FARM_OPERATOR_TOKEN for submit, status and
    /// cancel; $FARM_WORKER_TOKEN for a worker).
    #[arg(long, value_name = "FILE")]
    token_file: Option<PathBuf>,
    /// CA certificate (PEM) for a TLS coordinator.
    #[arg(long, value_name = "PEM")]
    ca: Option<PathBuf>,
}

impl Connect {
    fn config(&self, role: Role) -> anyhow::Result<ClientConfig> {
        Ok(ClientConfig {
            endpoint: self.coordinator.clone(),
            token: token(&self.token_file, role.env())?,
            ca: self.ca.clone(),
        })
    }
}

async fn shutdown_signal() {
    use tokio::signal::unix::{signal, SignalKind};
    let mut term = match signal(SignalKind::terminate()) {
        Ok(s) => s,
        Err(_) => {
            let _ = tokio::signal::ctrl_c().await;
            return;
        }
    };
    tokio::select! {
        _ = tokio::signal::ctrl_c() => {}
        _ = term.recv() => {}
    }
}

fn rpc_err(s: tonic::Status) -> anyhow::Error {
    if s.code() == tonic::Code::InvalidArgument {
        InputError(s.message().to_string()).into()
    } else {
        anyhow::anyhow!("{:?}: {}", s.code(), s.message())
    }
}

/// Progress bars per phase, with rate and ETA.
struct Bars {
    _multi: MultiProgress,
    label: ProgressBar,
    shard: ProgressBar,
}

impl Bars {
    fn new() -> Self {
        let multi = MultiProgress::new();
        let style = ProgressStyle::with_template(
            "{prefix:>7} [{bar:30}] {pos}/{len} tasks {per_sec} eta {eta} {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ");
        let label = multi.add(
            ProgressBar::new(0)
                .with_style(style.clone())
                .with_prefix("label"),
        );
        let shard = multi.add(ProgressBar::new(0).with_style(style).with_prefix("render"));
        Bars {
            _multi: multi,
            label,
            shard,
        }
    }

    fn update(&self, s: &StatusView) {
        for (p, bar) in s.phases.iter().zip([&self.label, &self.shard]) {
            bar.set_length(p.total);
            bar.set_position(p.done);
            bar.set_message(format!(
                "{} running, {} quarantined, {} workers",
                p.running, p.quarantined, s.workers
            ));
        }
        if s.is_over() {
            self.label.finish();
            self.shard.finish();
        }
    }
}
