//! `farm cancel`: stop a job, keeping what it published.

use clap::Args;

use farm_rpc::client::connect;
use farm_schemas::pb::rpc;

use super::{rpc_err, runtime, Connect, Role};

/// Arguments of `farm cancel`.
#[derive(Debug, Args)]
pub struct CancelArgs {
    /// The job.
    job: u64,
    #[command(flatten)]
    connect: Connect,
}

/// Runs `farm cancel`.
pub fn cancel(args: CancelArgs) -> anyhow::Result<()> {
    runtime()?.block_on(async move {
        let mut c = connect(&args.connect.config(Role::Operator)?).await?;
        let r = c
            .cancel(rpc::CancelRequest { job_id: args.job })
            .await
            .map_err(rpc_err)?
            .into_inner();
        println!(
            "job {} {}",
            args.job,
            if r.cancelled {
                "cancelled"
            } else {
                "already over"
            }
        );
        Ok(())
    })
}
