//! `farm worker`: lease, label, render and publish until told to stop.

use std::time::Duration;

use clap::Args;

use farm_agent::{self as agent, AgentConfig};

use super::{runtime, shutdown_signal, Connect, Role};

/// Arguments of `farm worker`.
#[derive(Debug, Args)]
pub struct WorkerArgs {
    #[command(flatten)]
    connect: Connect,
    /// Threads for label tasks.
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Name in the coordinator's logs and console (default: HOST-PID).
    #[arg(long)]
    name: Option<String>,
    /// Exit after the coordinator has been unreachable this many seconds.
    #[arg(long, default_value_t = 60)]
    give_up_s: u64,
}

/// `HOST-PID`: in a container every worker is process 1, so the host name (the container's,
/// the pod's) is what tells them apart in the coordinator's logs and console.
fn default_name() -> String {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap_or_default();
    let host = host.trim();
    let host = if host.is_empty() { "worker" } else { host };
    format!("{host}-{}", std::process::id())
}

/// Runs `farm worker` until SIGTERM/SIGINT (its lease is handed back).
pub fn worker(args: WorkerArgs) -> anyhow::Result<()> {
    farm_worker::failpoint::check_env()?;
    let cfg = AgentConfig {
        client: args.connect.config(Role::Worker)?,
        name: args.name.unwrap_or_else(default_name),
        threads: args.threads.max(1),
        give_up_after: Duration::from_secs(args.give_up_s),
    };
    runtime()?.block_on(async move {
        let (tx, rx) = tokio::sync::watch::channel(false);
        tokio::spawn(async move {
            shutdown_signal().await;
            let _ = tx.send(true);
        });
        let stats = agent::run(cfg, rx).await?;
        eprintln!(
            "worker stopped: {} completed, {} refused, {} failed, {} handed back",
            stats.completed, stats.refused, stats.failed, stats.handed_back
        );
        Ok(())
    })
}
